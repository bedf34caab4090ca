//! The node's ROS parameters: the configuration's keys declared with their values, every set
//! checked as the configuration file is, accepted changes sent to the event loop.

use crate::config::{Config, RawConfig};
use crate::node::params::{changed, declared, ParamValue};
use ros2_client::{NodeOptions, ParameterValue};
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc::UnboundedSender;

fn to_ros(v: ParamValue) -> ParameterValue {
    match v {
        ParamValue::NotSet => ParameterValue::NotSet,
        ParamValue::Bool(b) => ParameterValue::Boolean(b),
        ParamValue::Integer(i) => ParameterValue::Integer(i),
        ParamValue::Double(d) => ParameterValue::Double(d),
        ParamValue::String(s) => ParameterValue::String(s),
        ParamValue::ByteArray(a) => ParameterValue::ByteArray(a),
        ParamValue::BoolArray(a) => ParameterValue::BooleanArray(a),
        ParamValue::IntegerArray(a) => ParameterValue::IntegerArray(a),
        ParamValue::DoubleArray(a) => ParameterValue::DoubleArray(a),
        ParamValue::StringArray(a) => ParameterValue::StringArray(a),
    }
}

fn from_ros(v: &ParameterValue) -> ParamValue {
    match v.clone() {
        ParameterValue::NotSet => ParamValue::NotSet,
        ParameterValue::Boolean(b) => ParamValue::Bool(b),
        ParameterValue::Integer(i) => ParamValue::Integer(i),
        ParameterValue::Double(d) => ParamValue::Double(d),
        ParameterValue::String(s) => ParamValue::String(s),
        ParameterValue::ByteArray(a) => ParamValue::ByteArray(a),
        ParameterValue::BooleanArray(a) => ParamValue::BoolArray(a),
        ParameterValue::IntegerArray(a) => ParamValue::IntegerArray(a),
        ParameterValue::DoubleArray(a) => ParamValue::DoubleArray(a),
        ParameterValue::StringArray(a) => ParamValue::StringArray(a),
    }
}

/// Declares every parameter on `options`; accepted changes go to `changes`.
pub(super) fn declare(
    options: NodeOptions,
    raw: &RawConfig,
    current: Arc<Mutex<RawConfig>>,
    changes: UnboundedSender<Config>,
) -> NodeOptions {
    let mut options = options;
    for (key, value) in declared(raw) {
        options = options.declare_parameter(key, to_ros(value));
    }
    let for_validator = Arc::clone(&current);
    // Every set reaches the validator (ros2-client's own type rule would refuse a wrong type
    // without naming the value), which refuses names that are not parameters of the node.
    options
        .allow_undeclared_parameters(true)
        .parameter_validator(Box::new(move |name, value| {
            let cur = for_validator
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            changed(&cur, name, &from_ros(value))
                .map(|_| ())
                .map_err(|e| e.to_string())
        }))
        .parameter_set_action(Box::new(move |name, value| {
            let mut cur = current
                .lock()
                .map_err(|_| "parameter state poisoned".to_string())?;
            let (raw, config) = changed(&cur, name, &from_ros(value)).map_err(|e| e.to_string())?;
            *cur = raw;
            changes
                .send(config)
                .map_err(|_| "the node is shutting down".to_string())?;
            log::info!("parameter {name} set to {value:?}");
            Ok(())
        }))
}
