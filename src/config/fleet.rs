//! The `fleet:` section: teaching shared with the other nodes of a fleet over DDS
//! (docs/fleet.md).

use super::ConfigError;
use crate::rule::Rule;
use serde::{Deserialize, Serialize};

/// Most records a node's fleet writer keeps for late joiners (RustDDS keeps at most 8192
/// samples of a writer).
pub const MAX_HISTORY_DEPTH: usize = 8192;
/// The default of `fleet.history_depth`.
pub const DEFAULT_HISTORY_DEPTH: usize = 1000;

/// `fleet:` section as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawFleet {
    /// Share every label and forget with the fleet, and learn theirs.
    pub enabled: bool,
    /// The fleet's name: its topics are `/stork_fleet/<name>/...`.
    pub name: String,
    /// The name this node's records carry ("" = the node's fully qualified name, e.g.
    /// `/robot_a/stork`).
    pub origin: String,
    /// Records the node's fleet writer keeps for nodes that join later (transient local).
    pub history_depth: usize,
    /// Seconds between the summaries of what this node holds (0: none).
    pub summary_period: f64,
}

impl Default for RawFleet {
    fn default() -> Self {
        Self {
            enabled: false,
            name: "default".to_string(),
            origin: String::new(),
            history_depth: DEFAULT_HISTORY_DEPTH,
            summary_period: 5.0,
        }
    }
}

/// Checked fleet settings.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetConfig {
    enabled: bool,
    name: String,
    origin: String,
    history_depth: usize,
    summary_period: f64,
}

/// Whether `t` is one token of a ROS name.
fn is_token(t: &str) -> bool {
    let mut chars = t.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl RawFleet {
    /// Checks the section.
    pub(super) fn validate(&self) -> Result<FleetConfig, ConfigError> {
        if !is_token(&self.name) {
            return Err(ConfigError::invalid(
                "fleet.name",
                Rule::RosToken(self.name.clone()),
            ));
        }
        if self.origin.chars().any(char::is_control) || self.origin.len() > 256 {
            return Err(ConfigError::invalid(
                "fleet.origin",
                Rule::Namespace(self.origin.clone()),
            ));
        }
        if !(self.origin.is_empty() || self.origin.starts_with('/')) {
            return Err(ConfigError::invalid(
                "fleet.origin",
                Rule::Namespace(self.origin.clone()),
            ));
        }
        let depth = self.history_depth as f64;
        Rule::within(depth, 1.0, false, MAX_HISTORY_DEPTH as f64, " records")
            .map_err(|r| ConfigError::invalid("fleet.history_depth", r))?;
        let p = self.summary_period;
        if p != 0.0 {
            Rule::within(p, 0.1, false, 3600.0, " s (or 0)")
                .map_err(|r| ConfigError::invalid("fleet.summary_period", r))?;
        }
        Ok(FleetConfig {
            enabled: self.enabled,
            name: self.name.clone(),
            origin: self.origin.clone(),
            history_depth: self.history_depth,
            summary_period: self.summary_period,
        })
    }
}

impl FleetConfig {
    /// Whether the node shares its teaching with the fleet.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The fleet's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The origin name records carry ("" = the node's fully qualified name).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Records kept for late joiners.
    pub fn history_depth(&self) -> usize {
        self.history_depth
    }

    /// Seconds between summaries (0: none).
    pub fn summary_period(&self) -> f64 {
        self.summary_period
    }

    /// The fleet's topic `leaf`, absolute: `/stork_fleet/<name>/<leaf>`.
    pub fn topic(&self, leaf: &str) -> String {
        format!("/stork_fleet/{}/{leaf}", self.name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_depths_and_periods_are_checked() {
        let ok = RawFleet::default().validate().unwrap();
        assert_eq!(ok.topic("records"), "/stork_fleet/default/records");
        let bad = |f: RawFleet| f.validate().unwrap_err().to_string();
        let e = bad(RawFleet {
            name: "lab-1".into(),
            ..RawFleet::default()
        });
        assert_eq!(
            e,
            "configuration key fleet.name: must be one token of a ROS name (a letter, then \
             letters, digits and '_'), got \"lab-1\""
        );
        let e = bad(RawFleet {
            history_depth: 0,
            ..RawFleet::default()
        });
        assert!(
            e.starts_with("configuration key fleet.history_depth: must be in [1, 8192]"),
            "{e}"
        );
        let e = bad(RawFleet {
            summary_period: 0.01,
            ..RawFleet::default()
        });
        assert!(
            e.starts_with("configuration key fleet.summary_period"),
            "{e}"
        );
        let e = bad(RawFleet {
            origin: "robot_a".into(),
            ..RawFleet::default()
        });
        assert!(e.starts_with("configuration key fleet.origin"), "{e}");
    }
}
