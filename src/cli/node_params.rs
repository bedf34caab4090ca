//! The node's ROS parameters: the configuration's keys, readable by any parameter client.
//! Those whose change makes sense while running are settable: decision settings, the
//! hyper-parameters of experts created from now on, the pairing tolerance and the automatic
//! grasp boundaries. Each change is checked as the configuration file is, then handed to the
//! state task.

use super::node::set_key;
use ros2_client::{NodeOptions, ParameterValue};
use serde_json::Value;
use std::sync::{Arc, Mutex};
use stork::config::{Config, RawConfig};
use tokio::sync::mpsc::UnboundedSender;

/// Keys that can change while the node runs.
pub const SETTABLE: [&str; 21] = [
    "decision.confidence_threshold",
    "decision.early_decision_steps",
    "decision.calibrated_variance",
    "decision.calibration_prior_steps",
    "decision.likelihood_temperature",
    "decision.novelty.min_history",
    "decision.novelty.min_sd",
    "decision.novelty.threshold",
    "expert.tau",
    "expert.capacity",
    "expert.length_scales",
    "expert.rho",
    "expert.signal_variance",
    "expert.noise_variance",
    "expert.novelty_eps",
    "node.sync_tolerance",
    "node.auto_grasp.enabled",
    "node.auto_grasp.contact_threshold",
    "node.auto_grasp.release_threshold",
    "node.auto_grasp.still_time",
    "node.auto_grasp.still_tolerance",
];

/// Keys shown but fixed for the node's lifetime (restart with `-p` to change them).
pub const FIXED: [&str; 7] = [
    "features.taxel_convention",
    "features.taxel_full_scale",
    "features.differenced",
    "decision.max_grasp_steps",
    "node.namespace",
    "node.joint_names",
    "node.finger_names",
];

fn get<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.').try_fold(v, |v, k| v.get(k))
}

/// A configuration value as a ROS parameter value.
fn to_param(v: &Value) -> ParameterValue {
    match v {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_f64() => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Value::Number(n) => ParameterValue::Integer(n.as_i64().unwrap_or(i64::MAX)),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Array(a) if a.iter().all(Value::is_string) => ParameterValue::StringArray(
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect(),
        ),
        Value::Array(a) => {
            ParameterValue::DoubleArray(a.iter().filter_map(Value::as_f64).collect())
        }
        _ => ParameterValue::NotSet,
    }
}

/// A ROS parameter value as a configuration value.
fn from_param(p: &ParameterValue) -> Value {
    match p {
        ParameterValue::Boolean(b) => Value::from(*b),
        ParameterValue::Integer(i) => Value::from(*i),
        ParameterValue::Double(d) => Value::from(*d),
        ParameterValue::String(s) => Value::from(s.clone()),
        ParameterValue::DoubleArray(a) => Value::from(a.clone()),
        ParameterValue::IntegerArray(a) => Value::from(a.clone()),
        ParameterValue::StringArray(a) => Value::from(a.clone()),
        ParameterValue::BooleanArray(a) => Value::from(a.clone()),
        ParameterValue::ByteArray(a) => Value::from(a.clone()),
        ParameterValue::NotSet => Value::Null,
    }
}

/// The configuration with one parameter changed, checked; the error says why not.
fn changed(
    current: &RawConfig,
    name: &str,
    value: &ParameterValue,
) -> Result<(RawConfig, Config), String> {
    let mut v = serde_json::to_value(current).map_err(|e| e.to_string())?;
    // Declaring a parameter sets it to its current value: no change, always accepted.
    let unchanged = get(&v, name).is_some_and(|old| to_param(old) == *value);
    if FIXED.contains(&name) && !unchanged {
        return Err(format!(
            "{name} cannot change while the node runs: restart it with -p {name}:=..."
        ));
    }
    if !SETTABLE.contains(&name) && !FIXED.contains(&name) {
        return Err(format!("{name} is not a stork parameter"));
    }
    set_key(&mut v, name, from_param(value)).map_err(|e| e.to_string())?;
    let raw: RawConfig = serde_json::from_value(v).map_err(|e| format!("{name}: {e}"))?;
    let config = raw.validate().map_err(|e| e.to_string())?;
    Ok((raw, config))
}

/// Declares every parameter on `options`; accepted changes go to `changes`.
pub fn declare(
    options: NodeOptions,
    raw: &RawConfig,
    changes: UnboundedSender<Config>,
) -> NodeOptions {
    let v = serde_json::to_value(raw).unwrap_or(Value::Null);
    let mut options = options;
    for key in SETTABLE.iter().chain(&FIXED) {
        if let Some(val) = get(&v, key) {
            options = options.declare_parameter(key, to_param(val));
        }
    }
    let current = Arc::new(Mutex::new(raw.clone()));
    let for_validator = Arc::clone(&current);
    options
        .parameter_validator(Box::new(move |name, value| {
            let cur = for_validator
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            changed(&cur, name, value).map(|_| ())
        }))
        .parameter_set_action(Box::new(move |name, value| {
            let mut cur = current
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            let (raw, config) = changed(&cur, name, value)?;
            *cur = raw;
            changes
                .send(config)
                .map_err(|_| "the node is shutting down".to_string())?;
            log::info!("parameter {name} set to {value:?}");
            Ok(())
        }))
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
            &ParameterValue::Double(0.5),
        )
        .unwrap();
        assert_eq!(
            (
                r.decision.confidence_threshold,
                c.decision.confidence_threshold
            ),
            (0.5, 0.5)
        );
        let (_, c) = changed(
            &raw,
            "expert.length_scales",
            &ParameterValue::DoubleArray(vec![50.0]),
        )
        .unwrap();
        assert_eq!(c.expert.length_scales()[0], 50.0);
        let e = changed(
            &raw,
            "decision.confidence_threshold",
            &ParameterValue::Double(1.5),
        )
        .unwrap_err();
        assert!(e.contains("must be in (0, 1]"), "{e}");
        let e = changed(&raw, "features.differenced", &ParameterValue::Boolean(true)).unwrap_err();
        assert!(e.contains("cannot change while the node runs"), "{e}");
        // Declaring a parameter sets it to its current value: that is no change and is accepted.
        changed(
            &raw,
            "features.differenced",
            &ParameterValue::Boolean(false),
        )
        .unwrap();
        let e = changed(&raw, "expert.capacity", &ParameterValue::String("x".into())).unwrap_err();
        assert!(e.contains("expert.capacity"), "{e}");
        assert!(changed(&raw, "nope", &ParameterValue::Integer(1)).is_err());
        let v = serde_json::to_value(&raw).unwrap();
        for k in SETTABLE.iter().chain(&FIXED) {
            assert!(get(&v, k).is_some(), "{k} is not a configuration key");
            assert!(
                !matches!(to_param(get(&v, k).unwrap()), ParameterValue::NotSet),
                "{k}"
            );
        }
    }
}
