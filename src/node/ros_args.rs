//! The ROS arguments of `stork node` (`--ros-args -p KEY:=VALUE --params-file FILE
//! -r __ns:=/NS --enclave /NAME --log-level [NAME:=]LEVEL`), applied to the configuration, and
//! the log filter `--log-level` gives.

use super::params::{flatten, set_key, ParamError};
use crate::config::RawConfig;
use serde_json::Value;
use std::path::PathBuf;
use thiserror::Error;

/// ROS arguments that cannot be applied.
#[derive(Debug, Error)]
pub enum RosArgsError {
    /// Arguments that are not ROS arguments.
    #[error("unexpected arguments {0:?}: ROS arguments follow --ros-args")]
    NotRosArgs(Vec<String>),
    /// A flag without its value.
    #[error("{flag} needs {what}")]
    Missing {
        /// The flag.
        flag: &'static str,
        /// What it needs.
        what: &'static str,
    },
    /// A malformed value.
    #[error("{flag} {value}: {rule}")]
    Malformed {
        /// The flag.
        flag: &'static str,
        /// The value given.
        value: String,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// A flag stork does not support.
    #[error(
        "unsupported ROS argument {0:?} (supported: -p, --params-file, -r __ns:=, --enclave, \
         --log-level)"
    )]
    Unsupported(String),
    /// A parameters file that cannot be read.
    #[error("cannot read --params-file {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A parameters file that is not a ROS 2 parameters file.
    #[error("--params-file {}: {reason}", path.display())]
    ParamsFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A parameter that does not fit the configuration.
    #[error(transparent)]
    Param(#[from] ParamError),
}

/// What the ROS arguments give: the configuration with their parameters and namespace applied,
/// the `--enclave NAME`, if any, and `use_sim_time`.
#[derive(Debug)]
pub struct RosArgs {
    /// The configuration.
    pub raw: RawConfig,
    /// The enclave named by `--enclave`.
    pub enclave: Option<String>,
    /// Whether the node follows `/clock` (`-p use_sim_time:=true`, as every ROS node takes it).
    pub use_sim_time: bool,
}

/// The ROS parameter every node has, which is not part of the configuration.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// Why `value` (as `given`) does not fit `key` of the configuration `base`, if it does not.
fn misfit(base: &Value, key: &str, value: &Value, given: &str) -> Option<ParamError> {
    let mut trial = base.clone();
    let e = match set_key(&mut trial, key, value.clone()) {
        Err(e) => return Some(e),
        Ok(()) => serde_json::from_value::<RawConfig>(trial).err()?,
    };
    // YAML's .nan and .inf, and what a float parser takes (nan, inf), arrive as text (JSON has
    // no form for them): say so rather than that text is not a number.
    let non_finite = |text: &str| {
        let t = text
            .trim()
            .trim_start_matches(['+', '-'])
            .to_ascii_lowercase();
        matches!(t.as_str(), ".nan" | ".inf" | "nan" | "inf" | "infinity")
    };
    let texts: Vec<&str> = match value {
        Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
        Value::String(t) => vec![t.as_str()],
        _ => vec![],
    };
    let reason = if texts.into_iter().any(non_finite) {
        "values must be finite".to_string()
    } else {
        e.to_string()
    };
    Some(ParamError::Type {
        key: key.to_string(),
        value: given.to_string(),
        reason,
    })
}

/// A ROS parameter value as YAML text parses (so `0.9`, `true`, `[a, b]`, `text`).
fn parse_value(text: &str) -> Value {
    match serde_saphyr::from_str::<Value>(text) {
        Ok(Value::Null) | Err(_) => Value::String(text.to_string()),
        Ok(v) => v,
    }
}

/// Applies `--ros-args` (`-p`, `--params-file`, `-r __ns:=`) to the raw configuration and
/// checks `--enclave NAME`.
pub fn apply_ros_args(raw: &RawConfig, args: &[String]) -> Result<RosArgs, RosArgsError> {
    let base = serde_json::to_value(raw).map_err(|e| ParamError::Shape(e.to_string()))?;
    let mut v = base.clone();
    let mut enclave = None;
    let mut sim = None;
    // Every parameter as given, to name the one that does not fit.
    let mut given: Vec<(String, Value, String)> = Vec::new();
    let mut set = |v: &mut Value, key: &str, value: Value, text: String| {
        if key == USE_SIM_TIME {
            sim = Some(value.as_bool().ok_or_else(|| ParamError::Type {
                key: key.to_string(),
                value: text,
                reason: "use_sim_time is true or false".into(),
            })?);
            return Ok(());
        }
        set_key(v, key, value.clone())?;
        given.push((key.to_string(), value, text));
        Ok::<(), ParamError>(())
    };
    if !args.is_empty() && args.first().map(String::as_str) != Some("--ros-args") {
        return Err(RosArgsError::NotRosArgs(args.to_vec()));
    }
    let mut it = args.iter().skip(1);
    let missing = |flag, what| RosArgsError::Missing { flag, what };
    while let Some(a) = it.next() {
        match a.as_str() {
            "-p" | "--param" => {
                let kv = it.next().ok_or(missing("-p", "KEY:=VALUE"))?;
                let (k, val) = kv.split_once(":=").ok_or_else(|| RosArgsError::Malformed {
                    flag: "-p",
                    value: kv.clone(),
                    rule: "expected KEY:=VALUE",
                })?;
                set(&mut v, k, parse_value(val), val.to_string())?;
            }
            "--params-file" => {
                let path = PathBuf::from(it.next().ok_or(missing("--params-file", "a file"))?);
                let text = std::fs::read_to_string(&path).map_err(|source| RosArgsError::Read {
                    path: path.clone(),
                    source,
                })?;
                let bad = |reason: String| RosArgsError::ParamsFile {
                    path: path.clone(),
                    reason,
                };
                let doc: Value = serde_saphyr::from_str(&text).map_err(|e| bad(e.to_string()))?;
                for (node, section) in doc.as_object().into_iter().flatten() {
                    if !(node == "stork" || node == "/**" || node.ends_with("/stork")) {
                        continue;
                    }
                    let params = section
                        .get("ros__parameters")
                        .and_then(Value::as_object)
                        .ok_or_else(|| bad(format!("{node} has no ros__parameters")))?;
                    for (k, val) in flatten("", params) {
                        let text = val.to_string();
                        set(&mut v, &k, val, text)?;
                    }
                }
            }
            "-e" | "--enclave" => {
                let e = it.next().ok_or(missing("--enclave", "a name"))?;
                if !e.starts_with('/') {
                    return Err(RosArgsError::Malformed {
                        flag: "--enclave",
                        value: e.clone(),
                        rule: "an enclave name is absolute, e.g. /stork",
                    });
                }
                enclave = Some(e.clone());
            }
            "--log-level" => {
                let l = it
                    .next()
                    .ok_or(missing("--log-level", "LEVEL or NAME:=LEVEL"))?;
                log_directive(l)?;
            }
            "-r" | "--remap" => {
                let r = it.next().ok_or(missing("-r", "FROM:=TO"))?;
                match r.split_once(":=") {
                    Some(("__ns", ns)) => {
                        set_key(&mut v, "node.namespace", Value::String(ns.into()))?
                    }
                    _ => {
                        return Err(RosArgsError::Malformed {
                            flag: "-r",
                            value: r.clone(),
                            rule: "only __ns:=/NAMESPACE is supported",
                        })
                    }
                }
            }
            other => return Err(RosArgsError::Unsupported(other.to_string())),
        }
    }
    let raw = serde_json::from_value(v).map_err(|e| {
        // Name the parameter that does not fit on its own, else the whole set.
        given
            .iter()
            .find_map(|(k, value, text)| misfit(&base, k, value, text))
            .unwrap_or_else(|| ParamError::Shape(e.to_string()))
    })?;
    Ok(RosArgs {
        raw,
        enclave,
        use_sim_time: sim.unwrap_or(false),
    })
}

/// One `--log-level` value as a `log` filter directive: `LEVEL` (every logger) or
/// `NAME:=LEVEL`. The node's logger is `stork` (or `NAMESPACE.stork`, as rcl names it); any other
/// name is a Rust module path with `.` for `::` (`rustdds`, `ros2_client.service`). Levels are
/// rcl's: debug, info, warn, error, fatal (as error), in any case.
fn log_directive(value: &str) -> Result<String, RosArgsError> {
    let malformed = |rule| RosArgsError::Malformed {
        flag: "--log-level",
        value: value.to_string(),
        rule,
    };
    let (name, level) = match value.split_once(":=") {
        Some((n, l)) => (Some(n.trim()), l),
        None => (None, value),
    };
    let level = match level.trim().to_ascii_lowercase().as_str() {
        "debug" => "debug",
        "info" => "info",
        "warn" | "warning" => "warn",
        "error" | "fatal" => "error",
        _ => return Err(malformed("a level is debug, info, warn, error or fatal")),
    };
    match name {
        None => Ok(level.to_string()),
        Some("") => Err(malformed("a logger name is not empty")),
        Some(n) if n == "stork" || n.ends_with(".stork") => Ok(format!("stork={level}")),
        Some(n) => Ok(format!("{}={level}", n.replace('.', "::"))),
    }
}

/// The `--log-level` flags of `args` (from `--ros-args` on), in order, as directives: `LEVEL`
/// or `TARGET=LEVEL` (see [`log_directive`]).
fn log_directives(args: &[String]) -> Result<Vec<String>, RosArgsError> {
    let mut out = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a != "--log-level" {
            continue;
        }
        let Some(v) = it.next() else { break };
        out.push(log_directive(v)?);
    }
    Ok(out)
}

/// The log filter (`env_logger` syntax) the `--log-level` flags of `args` (from `--ros-args`
/// on) give, `None` without one: a bare level sets every logger, named levels add to it (warn
/// when no bare level is given), the last flag for a name wins.
pub fn log_filter(args: &[String]) -> Result<Option<String>, RosArgsError> {
    let directives = log_directives(args)?;
    if directives.is_empty() {
        return Ok(None);
    }
    let (named, bare): (Vec<String>, Vec<String>) =
        directives.into_iter().partition(|d| d.contains('='));
    let base = bare.last().cloned().unwrap_or_else(|| "warn".to_string());
    let mut spec = vec![base];
    spec.extend(named);
    Ok(Some(spec.join(",")))
}

/// The lowest level the node logs to `/rosout`: info, as rclcpp's default, or what
/// `--log-level` sets for every logger or for the node's (`stork`), the last flag winning.
pub fn node_log_level(args: &[String]) -> Result<log::Level, RosArgsError> {
    let mut level = log::Level::Info;
    for d in log_directives(args)? {
        let (target, l) = match d.split_once('=') {
            Some((t, l)) => (Some(t), l),
            None => (None, d.as_str()),
        };
        if target.is_none_or(|t| t == "stork") {
            level = l.parse().unwrap_or(log::Level::Info);
        }
    }
    Ok(level)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_levels_as_rcl_takes_them() {
        let f = |a: &[&str]| log_filter(&args(a));
        assert_eq!(f(&["--ros-args"]).unwrap(), None);
        assert_eq!(
            f(&["--ros-args", "--log-level", "DEBUG"]).unwrap().unwrap(),
            "debug"
        );
        assert_eq!(
            f(&[
                "--ros-args",
                "--log-level",
                "right_hand.stork:=info",
                "--log-level",
                "rustdds.discovery:=fatal"
            ])
            .unwrap()
            .unwrap(),
            "warn,stork=info,rustdds::discovery=error"
        );
        let e = f(&["--ros-args", "--log-level", "loud"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("--log-level loud: a level is debug"), "{e}");
        let raw = RawConfig::default();
        assert!(apply_ros_args(&raw, &args(&["--ros-args", "--log-level", "info"])).is_ok());
        let e = apply_ros_args(&raw, &args(&["--ros-args", "--log-level", ":=info"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("logger name"), "{e}");
        let level = |a: &[&str]| node_log_level(&args(a)).unwrap();
        assert_eq!(level(&["--ros-args"]), log::Level::Info);
        assert_eq!(
            level(&["--ros-args", "--log-level", "stork:=error"]),
            log::Level::Error
        );
        assert_eq!(
            level(&["--ros-args", "--log-level", "rustdds:=debug"]),
            log::Level::Info
        );
        assert_eq!(
            level(&["--ros-args", "--log-level", "warn"]),
            log::Level::Warn
        );
    }

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn ros_args_override_the_configuration() {
        let dir = std::env::temp_dir().join(format!("stork-params-{}.yaml", std::process::id()));
        std::fs::write(
            &dir,
            "stork:\n  ros__parameters:\n    decision.early_decision_steps: 4\n    expert:\n      capacity: 77\n",
        )
        .unwrap();
        let raw = apply_ros_args(
            &RawConfig::default(),
            &args(&[
                "--ros-args",
                "-p",
                "decision.confidence_threshold:=0.9",
                "--params-file",
                dir.to_str().unwrap(),
                "-r",
                "__ns:=/right_hand",
            ]),
        )
        .unwrap()
        .raw;
        assert_eq!(raw.decision.confidence_threshold, 0.9);
        assert_eq!(raw.decision.early_decision_steps, 4);
        assert_eq!(raw.expert.params.capacity, 77);
        assert_eq!(
            raw.expert.params.tau, 5,
            "a nested section changes only the keys it names"
        );
        assert_eq!(raw.node.namespace, "/right_hand");
        let raw = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "node.model_dir:=", "-r", "__ns:=/"]),
        )
        .unwrap()
        .raw;
        assert_eq!(
            (raw.node.model_dir.as_str(), raw.node.namespace.as_str()),
            ("", "/")
        );
        raw.validate().unwrap();
        let e = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "expert.capacity:=many"]),
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("expert.capacity = many"),
            "the key and the value as given: {e}"
        );
        for nan in [".nan", ".inf", "-.inf"] {
            let e = apply_ros_args(
                &RawConfig::default(),
                &args(&[
                    "--ros-args",
                    "-p",
                    &format!("decision.confidence_threshold:={nan}"),
                ]),
            )
            .unwrap_err()
            .to_string();
            assert!(
                e.contains(&format!("decision.confidence_threshold = {nan}"))
                    && e.contains("must be finite"),
                "{e}"
            );
        }
        // A null unsets an optional section, as in the configuration file; text that spells
        // "inf" is text where the key takes text.
        let raw = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "node.model_dir:=inf"]),
        )
        .unwrap()
        .raw;
        assert_eq!(raw.node.model_dir, "inf");
        let dir = std::env::temp_dir().join(format!("stork-null-{}.yaml", std::process::id()));
        std::fs::write(
            &dir,
            "stork:\n  ros__parameters:\n    features: {normalisation: null}\n",
        )
        .unwrap();
        let file = dir.to_str().unwrap();
        assert!(apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "--params-file", file])
        )
        .unwrap()
        .raw
        .features
        .normalisation
        .is_none());
        let sim = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "use_sim_time:=true"]),
        )
        .unwrap();
        assert!(sim.use_sim_time);
        assert!(apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "use_sim_time:=3"])
        )
        .is_err());
        let e = apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "-p", "decision.nope:=1"]),
        )
        .unwrap_err();
        assert!(e.to_string().contains("nope"), "{e}");
        assert!(apply_ros_args(
            &RawConfig::default(),
            &args(&["--ros-args", "--enclave", "x"])
        )
        .is_err());
        let with_enclave = args(&[
            "--ros-args",
            "-p",
            "decision.confidence_threshold:=0.8",
            "-e",
            "/s",
        ]);
        let parsed = apply_ros_args(&RawConfig::default(), &with_enclave).unwrap();
        assert_eq!(parsed.enclave.as_deref(), Some("/s"));
        assert_eq!(parsed.raw.decision.confidence_threshold, 0.8);
        let none = apply_ros_args(&RawConfig::default(), &args(&["--ros-args"])).unwrap();
        assert_eq!(none.enclave, None);
        assert!(matches!(
            apply_ros_args(&RawConfig::default(), &args(&["stray"])),
            Err(RosArgsError::NotRosArgs(_))
        ));
    }
}
