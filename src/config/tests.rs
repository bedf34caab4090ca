//! The configuration's checks: defaults, keys and rules, hand profiles, refusals.
use super::*;
use crate::rule::Rule;
use crate::tactile::{HandProfile, ProfileError, TaxelConvention};

#[test]
fn the_tactile_type_is_one_of_two_names() {
    assert_eq!(
        Config::from_yaml("").unwrap().node.tactile_type(),
        TactileType::Stork
    );
    let c = Config::from_yaml("node: {tactile_type: tactile_msgs/msg/TactileState}").unwrap();
    assert_eq!(c.node.tactile_type(), TactileType::TactileMsgs);
    assert_eq!(c.node.tactile_type().package(), "tactile_msgs");
    let e = Config::from_yaml("node: {tactile_type: tactile_msgs/TactileState}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tactile_msgs/msg/TactileState"), "{e}");
}

#[test]
fn empty_text_gives_the_paper_defaults() {
    let c = Config::from_yaml("").unwrap();
    assert_eq!(c.expert().capacity(), 500);
    assert_eq!(c.expert().length_scales(), &[100.0; 34][..]);
    assert_eq!(
        c.features().hand(),
        &HandProfile::icub(TaxelConvention::DATASET)
    );
    assert_eq!(c.decision().params().confidence_threshold, 0.99);
    let shipped = include_str!("../../config/stork.yaml");
    assert_eq!(RawConfig::from_yaml(shipped).unwrap(), RawConfig::default());
}

/// The error of `yaml`, which must not pass.
fn refusal(yaml: &str) -> ConfigError {
    Config::from_yaml(yaml).expect_err(yaml)
}

/// The key and rule of a refusal of one of [`Rule`]'s.
fn broken(yaml: &str) -> (String, Rule) {
    match refusal(yaml) {
        ConfigError::Invalid { key, rule } => (key, rule),
        e => panic!("{yaml}: {e:?} is not a rule of the configuration"),
    }
}

#[test]
fn errors_name_the_key_and_the_rule() {
    assert_eq!(
        broken("decision:\n  confidence_threshold: 1.5\n"),
        (
            "decision.confidence_threshold".into(),
            Rule::Within {
                lo: 0.0,
                lo_open: true,
                hi: 1.0,
                note: "",
                got: 1.5
            }
        )
    );
    assert_eq!(
        refusal("decision:\n  confidence_threshold: 1.5\n").to_string(),
        "configuration key decision.confidence_threshold: must be in (0, 1], got 1.5"
    );
    assert_eq!(
        broken("decision: {calibration_prior_steps: -1}"),
        (
            "decision.calibration_prior_steps".into(),
            Rule::NonNegative(-1.0)
        )
    );
    assert_eq!(
        broken("hand: {taxels: [12, 12]}"),
        (
            "hand.taxels".into(),
            Rule::OnePerPatch { patches: 5, got: 2 }
        )
    );
    assert_eq!(
        broken("expert: {input_dim: 21}"),
        (
            "expert.input_dim".into(),
            Rule::ObservationSize {
                hand: "icub_right_hand".into(),
                size: 34,
                got: 21
            }
        )
    );
    assert_eq!(
        broken("features:\n  normalisation: {encoder_range: [1, 0], pressure_range: [0, 255]}\n"),
        (
            "features.normalisation.encoder_range".into(),
            Rule::Range { lo: 1.0, hi: 0.0 }
        )
    );
    assert_eq!(
        broken("features: {taxel_full_scale: .inf}").0,
        "features.taxel_full_scale"
    );
    for (yaml, key, list) in [
        ("hand: {joints: [a, b, a]}", "hand.joints", "joint"),
        ("hand: {patches: [a, b, c, d, a]}", "hand.patches", "patch"),
    ] {
        match refusal(yaml) {
            ConfigError::Hand {
                key: k,
                source: ProfileError::Names { list: l, .. },
            } => assert_eq!((k, l), (key, list), "{yaml}"),
            e => panic!("{yaml}: {e:?}"),
        }
    }
    for (yaml, key) in [
        ("expert:\n  rho: -1\n", "expert.rho"),
        ("expert:\n  length_scales: [1, 2]\n", "expert.length_scales"),
    ] {
        let e = refusal(yaml);
        assert!(matches!(e, ConfigError::Expert { .. }), "{yaml}: {e:?}");
        assert_eq!(e.key(), Some(key), "{yaml}");
        assert!(e
            .to_string()
            .starts_with(&format!("configuration key {key}:")));
    }
}

#[test]
fn each_node_setting_is_checked_by_its_owner() {
    for (yaml, key, rule) in [
        (
            "node: {sync_tolerance: -0.5}",
            "node.sync_tolerance",
            Rule::NonNegative(-0.5),
        ),
        (
            "node: {finished_grasps_kept: 0}",
            "node.finished_grasps_kept",
            Rule::AtLeast { min: 1, got: 0 },
        ),
        (
            "node: {future_stamp_tolerance: 0}",
            "node.future_stamp_tolerance",
            Rule::Positive(0.0),
        ),
        (
            "node: {stamp_reanchor_after: 0}",
            "node.stamp_reanchor_after",
            Rule::Within {
                lo: 1.0,
                lo_open: false,
                hi: 10_000.0,
                note: " messages",
                got: 0.0,
            },
        ),
        (
            "node: {diagnostics_period: 0}",
            "node.diagnostics_period",
            Rule::Within {
                lo: 0.001,
                lo_open: false,
                hi: 86_400.0,
                note: " s",
                got: 0.0,
            },
        ),
        (
            "node: {sensor_timeout: 0}",
            "node.sensor_timeout",
            Rule::Positive(0.0),
        ),
        (
            "node: {sensor_timeout: -2.5}",
            "node.sensor_timeout",
            Rule::Positive(-2.5),
        ),
        (
            "node: {namespace: robot}",
            "node.namespace",
            Rule::Namespace("robot".into()),
        ),
        (
            "node: {auto_grasp: {still_time: -1}}",
            "node.auto_grasp.still_time",
            Rule::NonNegative(-1.0),
        ),
        (
            "node: {auto_grasp: {contact_threshold: 10, release_threshold: 12}}",
            "node.auto_grasp.release_threshold",
            Rule::NotAbove {
                other: "contact_threshold",
                limit: 10.0,
                got: 12.0,
            },
        ),
    ] {
        assert_eq!(broken(yaml), (key.to_string(), rule), "{yaml}");
    }
}

#[test]
fn a_hand_profile_sets_the_observation() {
    let c = Config::from_yaml(
        "hand:\n  name: gripper\n  joints: []\n  patches: [left, right, palm]\n  \
         taxels: [4, 4, 1]\n  conventions: [inverted, inverted, compensated]\n\
         features: {taxel_full_scale: 4095}\n",
    )
    .unwrap();
    let h = c.features().hand();
    assert_eq!((h.name(), h.obs_dim()), ("gripper", 15));
    assert_eq!(c.expert().input_dim(), 15);
    assert_eq!(c.expert().output_dim(), 15);
    let conv: Vec<_> = h.patches().iter().map(|p| p.convention).collect();
    let inv = TaxelConvention::Inverted { full_scale: 4095.0 };
    assert_eq!(conv, [inv, inv, TaxelConvention::Compensated]);
    assert_eq!(h.patches()[2].taxels, 1);
    let e = Config::from_yaml("hand: {joints: [], patches: []}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least one joint or one patch"), "{e}");
    let e = Config::from_yaml("hand: {taxels: [0]}")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("hand.taxels: patch \"thumb\" has 0 taxels"),
        "{e}"
    );
}

#[test]
fn sizes_that_cannot_be_allocated_are_refused() {
    // Reproducers of the config_yaml fuzz target (fuzz/corpus/config_yaml/regression_*):
    // sizes that simple range checks pass but that cannot be allocated when the classifier
    // or an expert is built.
    for (yaml, key, value) in [
        (
            "expert: {capacity: 100000000}",
            "expert.capacity",
            "capacity 100000000",
        ),
        (
            "expert: {capacity: 30000}",
            "expert.capacity",
            "capacity 30000",
        ),
        (
            "expert: {tau: 1000000000000000000}",
            "expert.tau",
            "tau 1000000000000000000",
        ),
        (
            "decision: {max_grasp_steps: 100000000000000}",
            "decision.max_grasp_steps",
            "got 100000000000000",
        ),
    ] {
        let e = Config::from_yaml(yaml).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(value), "{yaml}: {e}");
    }
    assert!(Config::from_yaml("decision: {max_grasp_steps: 100000}").is_ok());
    assert!(Config::from_yaml("expert: {capacity: 8000}").is_ok());
}

#[test]
fn prediction_precision_is_an_expert_key() {
    for yaml in ["", "expert: {capacity: 50}"] {
        let c = Config::from_yaml(yaml).unwrap();
        assert_eq!(c.prediction_precision(), Precision::F32, "{yaml:?}");
    }
    let c = Config::from_yaml("expert: {prediction_precision: f64, capacity: 50}").unwrap();
    assert_eq!(c.prediction_precision(), Precision::F64);
    assert_eq!(c.expert().capacity(), 50);
    let e = Config::from_yaml("expert: {prediction_precision: f16}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("f16") && e.contains("f32"), "{e}");
    for typo in ["expert: {prediction_precison: f32}", "expert: {capacty: 5}"] {
        assert!(Config::from_yaml(typo).is_err(), "{typo}");
    }
}

#[test]
fn unknown_keys_and_types_are_refused_with_a_location() {
    let e = Config::from_yaml("expert:\n  tua: 5\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tua"), "{e}");
    let e = Config::from_yaml("features:\n  differenced: maybe\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") || e.contains("2:"), "{e}");
}

#[test]
fn taxel_positions_and_pressure_ranges_are_checked_per_patch() {
    use crate::tactile::{HandLayout, ICUB_TAXEL_POSITIONS};
    // The shipped profile: every iCub fingertip laid out as published, its layout unchanged.
    let c = Config::from_yaml("").unwrap();
    let h = c.features().hand();
    assert!(h
        .patches()
        .iter()
        .all(|p| p.positions.as_deref() == Some(&ICUB_TAXEL_POSITIONS[..])));
    assert_eq!(h.layout(), HandLayout::icub());
    assert!(h.patches().iter().all(|p| p.pressure_range.is_none()));
    // Positions and ranges are no part of what a saved model records.
    let bare: Vec<_> = h
        .patches()
        .iter()
        .map(|p| crate::tactile::Patch::new(&p.name, p.taxels, p.convention))
        .collect();
    let bare = crate::tactile::HandProfile::new(h.name(), h.joints().to_vec(), bare).unwrap();
    assert_eq!(bare.layout(), h.layout());
    // A hand section without positions: none; one range for all, or one per patch.
    let c = Config::from_yaml(
        "hand: {name: pads, joints: [], patches: [l, r], taxels: [2], \
         pressure_ranges: [[0, 40]], taxel_positions: [[[0, 0, 0], [0.01, 0, 0]], [[0, 0, 0], [0, 0.01, 0]]]}",
    )
    .unwrap();
    let h = c.features().hand();
    assert_eq!(
        h.patches()[1].positions,
        Some(vec![[0.0; 3], [0.0, 0.01, 0.0]])
    );
    assert_eq!(h.patches()[1].pressure_range, Some((0.0, 40.0)));
    let c =
        Config::from_yaml("hand: {name: pads, joints: [], patches: [l, r], taxels: [2]}").unwrap();
    assert!(c
        .features()
        .hand()
        .patches()
        .iter()
        .all(|p| p.positions.is_none()));
    let refused = |yaml: &str| match refusal(yaml) {
        ConfigError::Hand { key, source } => (key, source),
        e => panic!("{yaml}: {e:?}"),
    };
    let (key, e) = refused(
        "hand: {patches: [a, b], taxels: [3, 2], taxel_positions: [[[0, 0, 0], [1, 0, 0]]]}",
    );
    assert_eq!(key, "hand.taxel_positions");
    assert_eq!(
        e,
        ProfileError::PositionCount {
            patch: "a".into(),
            taxels: 3,
            positions: 2
        }
    );
    assert_eq!(
        e.to_string(),
        "patch \"a\" has 3 taxels but 2 taxel positions: one per taxel"
    );
    let (key, e) = refused("hand: {patches: [a], taxels: [1], taxel_positions: [[[0, .nan, 0]]]}");
    assert_eq!(key, "hand.taxel_positions");
    assert!(
        matches!(e, ProfileError::PositionNotFinite { taxel: 0, .. }),
        "{e:?}"
    );
    let (key, e) = refused("hand: {patches: [a, b], pressure_ranges: [[0, 10], [5, 5]]}");
    assert_eq!(key, "hand.pressure_ranges");
    assert_eq!(
        e.to_string(),
        "patch \"b\": pressure range [5, 5] must be finite with low < high"
    );
    assert_eq!(
        broken("hand: {patches: [a, b, c], pressure_ranges: [[0, 1], [0, 1]]}"),
        (
            "hand.pressure_ranges".to_string(),
            Rule::OnePerPatch { patches: 3, got: 2 }
        )
    );
}
