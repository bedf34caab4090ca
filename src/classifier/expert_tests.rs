//! Unit tests of the experts: their formats, kept histories and refusals, and their precision
//! in a registry.
use super::*;
use crate::classifier::ExpertRegistry;
use crate::gp::{Precision, StorkConfig, StorkParams};

/// Small experts of the iCub observation: capacity 8, window 2 (`tau`).
pub(crate) fn small_config() -> StorkConfig {
    StorkParams {
        capacity: 8,
        tau: 2,
        ..StorkParams::default()
    }
    .validate()
    .unwrap()
}

/// The configuration of [`overflowing_expert`] (before the damage).
pub(crate) fn overflowing_config() -> StorkConfig {
    StorkParams {
        capacity: 8,
        tau: 2,
        signal_variance: 0.123456789,
        ..StorkParams::default()
    }
    .validate()
    .unwrap()
}

/// A loadable expert "book" (every value finite) whose signal variance is subnormal, as a
/// damaged file with a valid CRC can hold (a model_snapshot fuzz seed): training divides by
/// it and overflows on any grasp.
pub(crate) fn overflowing_expert() -> Expert {
    let mut reg = ExpertRegistry::new(overflowing_config());
    reg.get_or_create("book").unwrap();
    let bytes = reg.forget("book").unwrap().to_bytes();
    let (sf2, tiny) = (
        0.123456789f64.to_le_bytes(),
        1.303759485931873e-309f64.to_le_bytes(),
    );
    let at = bytes.windows(8).position(|w| w == sf2).unwrap();
    let mut damaged = bytes.clone();
    damaged[at..at + 8].copy_from_slice(&tiny);
    Expert::from_bytes(&damaged).unwrap()
}

#[test]
fn older_experts_load_without_what_their_version_lacks_and_save_as_the_current_one() {
    let mut e = Expert::new("cup", StorkGp::new(overflowing_config())).unwrap();
    e.record_own_score(-3.0);
    e.record_evidence(Evidence {
        others: vec![("book".into(), vec![-4.0])],
    });
    let v1 = postcard::to_stdvec(&ExpertRecordV1 {
        version: 1,
        name: "cup".into(),
        grasps_learned: 2,
        history: e.history().clone(),
        residuals: Residuals::default(),
        model: e.model().to_bytes(),
    })
    .unwrap();
    let old = Expert::from_bytes(&v1).unwrap();
    assert_eq!((old.name(), old.grasps_learned()), ("cup", 2));
    assert_eq!(old.history().count(), 1);
    assert!(old.own_scores().is_empty() && old.evidence().is_empty());
    let again = Expert::from_bytes(&e.to_bytes()).unwrap();
    assert_eq!(again.own_scores(), [-3.0]);
    assert_eq!(again.evidence(), e.evidence());
    // A registry of version-1 bytes loads too; an unknown version is refused by number.
    let reg = postcard::to_stdvec(&(1u32, vec![v1.clone()])).unwrap();
    assert_eq!(
        ExpertRegistry::from_bytes(overflowing_config(), &reg)
            .unwrap()
            .len(),
        1
    );
    // Version 2: scores and evidence, no one-step changes.
    e.record_changes(&[1.0; 3], 2);
    let v2 = postcard::to_stdvec(&ExpertRecordV2 {
        version: 2,
        name: "cup".into(),
        grasps_learned: 2,
        history: e.history().clone(),
        residuals: Residuals::default(),
        own_scores: e.own_scores().to_vec(),
        evidence: e.evidence().to_vec(),
        model: e.model().to_bytes(),
    })
    .unwrap();
    let two = Expert::from_bytes(&v2).unwrap();
    assert_eq!(two.own_scores(), [-3.0]);
    assert_eq!(two.changes().steps(), 0);
    let again = Expert::from_bytes(&e.to_bytes()).unwrap();
    assert_eq!(again.changes(), e.changes());
    let mut v4 = v1;
    v4[0] = 4;
    let err = Expert::from_bytes(&v4).unwrap_err().to_string();
    assert!(err.contains("version 4"), "{err}");
}

#[test]
fn own_scores_and_evidence_keep_the_most_recent() {
    let mut e = Expert::new("cup", StorkGp::new(overflowing_config())).unwrap();
    for i in 0..OWN_SCORES_KEPT + 5 {
        e.record_own_score(-(i as f64));
        e.record_evidence(Evidence {
            others: vec![("book".into(), vec![i as f64])],
        });
    }
    e.record_own_score(f64::NAN);
    assert_eq!(e.own_scores().len(), OWN_SCORES_KEPT);
    assert_eq!(e.own_scores()[0], -5.0);
    assert_eq!(e.evidence().len(), EVIDENCE_KEPT);
    let last = (OWN_SCORES_KEPT + 4) as f64;
    assert_eq!(e.evidence().last().unwrap().others[0].1, [last]);
}

#[test]
fn a_grasp_that_would_overflow_the_model_is_refused_and_changes_nothing() {
    let mut e = overflowing_expert();
    let before = e.to_bytes();
    let grasp: Vec<Observation> = (0..4).map(|t| vec![t as f64; 34]).collect();
    let err = e.learn_grasp(&grasp).unwrap_err().to_string();
    assert!(err.contains("non-finite") && err.contains("book"), "{err}");
    assert_eq!(e.to_bytes(), before);
    assert_eq!(e.grasps_learned(), 0);
}

#[test]
fn every_expert_predicts_at_the_registry_precision() {
    let mut reg = ExpertRegistry::new(small_config());
    let precisions = |r: &ExpertRegistry| -> Vec<Precision> {
        r.experts()
            .iter()
            .map(|e| e.model().prediction_precision())
            .collect()
    };
    reg.get_or_create("cup").unwrap();
    reg.set_prediction_precision(Precision::F32);
    reg.get_or_create("book").unwrap();
    let saved = reg.experts()[0].to_bytes();
    reg.forget("cup").unwrap();
    reg.insert(Expert::from_bytes(&saved).unwrap()).unwrap();
    assert_eq!(precisions(&reg), [Precision::F32; 2]);
    let mut copy = reg.experts()[0].clone();
    copy.model_mut().set_prediction_precision(Precision::F64);
    reg.replace(0, copy);
    assert_eq!(precisions(&reg), [Precision::F32; 2]);
    reg.set_prediction_precision(Precision::F64);
    assert_eq!(precisions(&reg), [Precision::F64; 2]);
    // Saved models do not carry the setting: they load in double precision.
    assert_eq!(
        Expert::from_bytes(&saved)
            .unwrap()
            .model()
            .prediction_precision(),
        Precision::F64
    );
}
