//! Fuzz body: the configuration loader (`stork::config`): YAML text to [`RawConfig`], its
//! validation, and what the node builds from a checked configuration (feature extractor,
//! classifier, pipeline, one expert).

use stork::classifier::StorkTc;
use stork::config::{ConfigError, RawConfig};
use stork::gp::StorkGp;
use stork::pipeline::Pipeline;

/// Runs one input; panics only if the library breaks a rule it promises.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let raw = match RawConfig::from_yaml(text) {
        Ok(raw) => raw,
        Err(e) => return check_error(&e),
    };
    let cfg = match raw.validate() {
        Ok(cfg) => cfg,
        Err(e) => return check_error(&e),
    };
    // Validation is a pure function of the parsed values.
    assert!(raw.clone().validate().is_ok());
    let tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    let mut pipeline = Pipeline::new(cfg.pipeline(), tc);
    pipeline.reconfigure(cfg.pipeline());
    let mut model = StorkGp::new(cfg.expert().clone());
    let mut mean = vec![0.0; cfg.expert().output_dim()];
    model.push(&vec![1.0; cfg.expert().input_dim()]);
    model.predict(&mut mean);
}

fn check_error(e: &ConfigError) {
    let msg = e.to_string();
    assert!(msg.starts_with("configuration "), "{msg}");
    if let ConfigError::Invalid { key, rule } = e {
        let section = key.split('.').next().unwrap_or("");
        assert!(
            ["features", "expert", "decision", "node", "hand"].contains(&section),
            "key {key:?} names a section"
        );
        assert!(!rule.to_string().is_empty());
    }
}
