//! The node's parameters: every key of the configuration, readable by any parameter client.
//! Those whose change makes sense while running are settable ([`SETTABLE`]): decision
//! settings, the hyper-parameters of experts created from now on, the pairing tolerance and
//! the automatic grasp boundaries. The others are declared but fixed for the node's lifetime
//! ([`FIXED`]; restart with `-p KEY:=VALUE` to change them). Each change is checked as the
//! configuration file is.

use crate::config::{Config, ConfigError, RawConfig};
use serde_json::Value;
use thiserror::Error;

/// Keys that can change while the node runs.
pub const SETTABLE: [&str; 27] = [
    "decision.confidence_threshold",
    "decision.early_decision_steps",
    "decision.calibrated_variance",
    "decision.calibration_prior_steps",
    "decision.likelihood",
    "decision.tail_dof",
    "decision.novelty.min_history",
    "decision.novelty.min_sd",
    "decision.novelty.threshold",
    "decision.new_object.enabled",
    "decision.new_object.spread",
    "decision.prune",
    "expert.tau",
    "expert.capacity",
    "expert.length_scales",
    "expert.rho",
    "expert.signal_variance",
    "expert.noise_variance",
    "expert.novelty_eps",
    "node.sync_tolerance",
    "node.future_stamp_tolerance",
    "node.stamp_reanchor_after",
    "node.auto_grasp.enabled",
    "node.auto_grasp.contact_threshold",
    "node.auto_grasp.release_threshold",
    "node.auto_grasp.still_time",
    "node.auto_grasp.still_tolerance",
];

/// Keys shown but fixed for the node's lifetime (restart with `-p` to change them).
pub const FIXED: [&str; 26] = [
    "hand.name",
    "hand.joints",
    "hand.patches",
    "hand.taxels",
    "hand.conventions",
    "features.taxel_convention",
    "features.taxel_full_scale",
    "features.differenced",
    "features.normalisation.encoder_range",
    "features.normalisation.pressure_range",
    "decision.max_grasp_steps",
    "expert.prediction_precision",
    "node.namespace",
    "node.sensor_qos",
    "node.tactile_type",
    "node.model_dir",
    "node.finished_grasps_kept",
    "node.diagnostics_period",
    "node.lifecycle",
    "node.marker_frame",
    "node.sensor_timeout",
    "fleet.enabled",
    "fleet.name",
    "fleet.origin",
    "fleet.history_depth",
    "fleet.summary_period",
];

/// A parameter's value, as ROS 2 types them.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    /// No value.
    NotSet,
    /// `bool`.
    Bool(bool),
    /// `int64`.
    Integer(i64),
    /// `double`.
    Double(f64),
    /// `string`.
    String(String),
    /// `byte[]`.
    ByteArray(Vec<u8>),
    /// `bool[]`.
    BoolArray(Vec<bool>),
    /// `int64[]`.
    IntegerArray(Vec<i64>),
    /// `double[]`.
    DoubleArray(Vec<f64>),
    /// `string[]`.
    StringArray(Vec<String>),
}

impl std::fmt::Display for ParamValue {
    /// The value as a ROS user writes it, with its type: `double NaN`, `string "x"`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotSet => write!(f, "not set"),
            Self::Bool(b) => write!(f, "bool {b}"),
            Self::Integer(i) => write!(f, "integer {i}"),
            Self::Double(d) => write!(f, "double {d}"),
            Self::String(s) => write!(f, "string {s:?}"),
            Self::ByteArray(a) => write!(f, "byte array {a:?}"),
            Self::BoolArray(a) => write!(f, "bool array {a:?}"),
            Self::IntegerArray(a) => write!(f, "integer array {a:?}"),
            Self::DoubleArray(a) => write!(f, "double array {a:?}"),
            Self::StringArray(a) => write!(f, "string array {a:?}"),
        }
    }
}

/// A parameter change or ROS argument that does not fit the configuration.
#[derive(Debug, Error)]
pub enum ParamError {
    /// A key that is not a parameter of the node.
    #[error("{0} is not a stork parameter")]
    Unknown(String),
    /// A fixed key given a new value while running.
    #[error("{0} cannot change while the node runs: restart it with -p {0}:=...")]
    Fixed(String),
    /// A dotted key whose prefix is a value, not a section.
    #[error("parameter {key}: {section} is not a section")]
    NotSection {
        /// The key.
        key: String,
        /// Its prefix that holds a value.
        section: String,
    },
    /// A value of the wrong type or shape for its key.
    #[error("parameter {key} = {value}: {reason}")]
    Type {
        /// The key.
        key: String,
        /// The value as given.
        value: String,
        /// Why it does not fit.
        reason: String,
    },
    /// The values do not fit the configuration (a key unknown to it, a wrong type).
    #[error("ROS parameters do not fit the configuration: {0}")]
    Shape(String),
    /// The configuration with the change breaks a rule.
    #[error(transparent)]
    Invalid(#[from] ConfigError),
}

/// The value at a dotted key.
fn get<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.').try_fold(v, |v, k| v.get(k))
}

/// Sets a dotted key of a JSON value (sections created as needed).
pub fn set_key(root: &mut Value, key: &str, value: Value) -> Result<(), ParamError> {
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, p) in parts.iter().enumerate() {
        let Value::Object(map) = node else {
            return Err(ParamError::NotSection {
                key: key.to_string(),
                section: parts[..i].join("."),
            });
        };
        if i + 1 == parts.len() {
            map.insert(p.to_string(), value);
            return Ok(());
        }
        node = map
            .entry(p.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    Ok(())
}

/// Nested maps as dotted keys: `{decision: {confidence_threshold: 0.9}}` becomes
/// `decision.confidence_threshold: 0.9` (so a nested params file changes only what it names).
pub fn flatten(prefix: &str, map: &serde_json::Map<String, Value>) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for (k, v) in map {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Object(m) => out.extend(flatten(&key, m)),
            other => out.push((key, other.clone())),
        }
    }
    out
}

/// A configuration value as a parameter value (an unset section's array, as
/// `features.normalisation` when absent, is an empty `double[]`).
fn to_param(v: &Value) -> ParamValue {
    match v {
        Value::Bool(b) => ParamValue::Bool(*b),
        Value::Number(n) if n.is_f64() => ParamValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Value::Number(n) => ParamValue::Integer(n.as_i64().unwrap_or(i64::MAX)),
        Value::String(s) => ParamValue::String(s.clone()),
        Value::Array(a) if !a.is_empty() && a.iter().all(|v| v.is_i64() || v.is_u64()) => {
            ParamValue::IntegerArray(a.iter().filter_map(Value::as_i64).collect())
        }
        Value::Array(a) if !a.is_empty() && a.iter().all(Value::is_string) => {
            ParamValue::StringArray(
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect(),
            )
        }
        Value::Array(a) => ParamValue::DoubleArray(a.iter().filter_map(Value::as_f64).collect()),
        Value::Null => ParamValue::DoubleArray(Vec::new()),
        Value::Object(_) => ParamValue::NotSet,
    }
}

/// A parameter value as a configuration value.
fn from_param(p: &ParamValue) -> Value {
    match p {
        ParamValue::Bool(b) => Value::from(*b),
        ParamValue::Integer(i) => Value::from(*i),
        ParamValue::Double(d) => Value::from(*d),
        ParamValue::String(s) => Value::from(s.clone()),
        ParamValue::DoubleArray(a) => Value::from(a.clone()),
        ParamValue::IntegerArray(a) => Value::from(a.clone()),
        ParamValue::StringArray(a) => Value::from(a.clone()),
        ParamValue::BoolArray(a) => Value::from(a.clone()),
        ParamValue::ByteArray(a) => Value::from(a.clone()),
        ParamValue::NotSet => Value::Null,
    }
}

/// The value of `key` in the configuration as it would be declared, if `key` is a parameter.
fn current(v: &Value, key: &str) -> Option<ParamValue> {
    if !(SETTABLE.contains(&key) || FIXED.contains(&key)) {
        return None;
    }
    // An absent optional section declares its keys empty.
    Some(get(v, key).map_or(ParamValue::DoubleArray(Vec::new()), to_param))
}

/// The configuration as the parameters see it.
fn as_value(raw: &RawConfig) -> Result<Value, ParamError> {
    serde_json::to_value(raw).map_err(|e| ParamError::Shape(e.to_string()))
}

/// Every parameter with its value in `raw`, settable ones first.
pub fn declared(raw: &RawConfig) -> Vec<(&'static str, ParamValue)> {
    let Ok(v) = as_value(raw) else {
        return Vec::new();
    };
    SETTABLE
        .iter()
        .chain(&FIXED)
        .filter_map(|&k| current(&v, k).map(|p| (k, p)))
        .collect()
}

/// The configuration with one parameter changed, checked; the error says why not. Setting a
/// parameter to its current value (as declaring it does) is no change and always accepted.
pub fn changed(
    raw: &RawConfig,
    name: &str,
    value: &ParamValue,
) -> Result<(RawConfig, Config), ParamError> {
    let mut v = as_value(raw)?;
    let Some(old) = current(&v, name) else {
        return Err(ParamError::Unknown(name.to_string()));
    };
    let finite = match value {
        ParamValue::Double(d) => d.is_finite(),
        ParamValue::DoubleArray(a) => a.iter().all(|d| d.is_finite()),
        _ => true,
    };
    if !finite {
        return Err(ParamError::Type {
            key: name.to_string(),
            value: value.to_string(),
            reason: "values must be finite".into(),
        });
    }
    if old == *value {
        return Ok((raw.clone(), raw.validate()?));
    }
    if FIXED.contains(&name) {
        return Err(ParamError::Fixed(name.to_string()));
    }
    set_key(&mut v, name, from_param(value))?;
    let changed: RawConfig = serde_json::from_value(v).map_err(|e| ParamError::Type {
        key: name.to_string(),
        value: value.to_string(),
        reason: e.to_string(),
    })?;
    let config = changed.validate()?;
    Ok((changed, config))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_are_checked_like_the_file() {
        let raw = RawConfig::default();
        let (r, c) = changed(
            &raw,
            "decision.confidence_threshold",
            &ParamValue::Double(0.5),
        )
        .unwrap();
        assert_eq!(
            (
                r.decision.confidence_threshold,
                c.decision().params().confidence_threshold
            ),
            (0.5, 0.5)
        );
        let (_, c) = changed(
            &raw,
            "expert.length_scales",
            &ParamValue::DoubleArray(vec![50.0]),
        )
        .unwrap();
        assert_eq!(c.expert().length_scales()[0], 50.0);
        let e = changed(
            &raw,
            "decision.confidence_threshold",
            &ParamValue::Double(1.5),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("must be in (0, 1]"), "{e}");
        let e = changed(&raw, "features.differenced", &ParamValue::Bool(true))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot change while the node runs"), "{e}");
        let e = changed(&raw, "expert.capacity", &ParamValue::String("x".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("expert.capacity") && e.contains("\"x\""), "{e}");
        for bad in [
            ParamValue::Double(f64::NAN),
            ParamValue::Double(f64::INFINITY),
            ParamValue::DoubleArray(vec![1.0, f64::NAN]),
        ] {
            let e = changed(&raw, "expert.length_scales", &bad)
                .or_else(|_| changed(&raw, "decision.confidence_threshold", &bad))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("must be finite") && e.contains(&bad.to_string()),
                "{e}"
            );
        }
        let e = changed(
            &raw,
            "decision.confidence_threshold",
            &ParamValue::Double(f64::NAN),
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "parameter decision.confidence_threshold = double NaN: values must be finite"
        );
        let e = changed(
            &raw,
            "decision.early_decision_steps",
            &ParamValue::Bool(true),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("decision.early_decision_steps = bool true"),
            "the key and the value as sent: {e}"
        );
        assert!(matches!(
            changed(&raw, "nope", &ParamValue::Integer(1)),
            Err(ParamError::Unknown(_))
        ));
    }

    #[test]
    fn every_key_is_declared_with_its_value_and_redeclaring_is_no_change() {
        let raw = RawConfig::default();
        let d = declared(&raw);
        assert_eq!(
            d.len(),
            SETTABLE.len() + FIXED.len(),
            "every key is declared"
        );
        for (k, v) in &d {
            assert!(!matches!(v, ParamValue::NotSet), "{k} has a value");
            // Declaring sets each parameter to its current value: accepted, nothing changes.
            let (r, _) = changed(&raw, k, v).unwrap_or_else(|e| panic!("{k}: {e}"));
            assert_eq!(r, raw, "{k}");
        }
        let get = |k: &str| d.iter().find(|(n, _)| *n == k).unwrap().1.clone();
        assert_eq!(
            get("node.sensor_qos"),
            ParamValue::String("best_effort".into())
        );
        assert_eq!(
            get("node.tactile_type"),
            ParamValue::String("stork_msgs/msg/TactileState".into())
        );
        assert_eq!(get("node.finished_grasps_kept"), ParamValue::Integer(16));
        assert_eq!(get("node.diagnostics_period"), ParamValue::Double(1.0));
        assert_eq!(get("node.model_dir"), ParamValue::String(String::new()));
        assert_eq!(
            get("features.normalisation.encoder_range"),
            ParamValue::DoubleArray(vec![])
        );
        let e = changed(&raw, "node.diagnostics_period", &ParamValue::Double(5.0)).unwrap_err();
        assert!(matches!(e, ParamError::Fixed(_)), "{e}");
    }
}
