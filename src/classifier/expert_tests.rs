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
    reg.set_prediction_precision(Precision::F32).unwrap();
    reg.get_or_create("book").unwrap();
    let saved = reg.experts()[0].to_bytes();
    reg.forget("cup").unwrap();
    reg.insert(Expert::from_bytes(&saved).unwrap()).unwrap();
    assert_eq!(precisions(&reg), [Precision::F32; 2]);
    let mut copy = reg.experts()[0].clone();
    copy.model_mut().set_prediction_precision(Precision::F64);
    reg.replace(0, copy);
    assert_eq!(precisions(&reg), [Precision::F32; 2]);
    reg.set_prediction_precision(Precision::F64).unwrap();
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

/// A grasp of the iCub observation's size whose values depend on `k`.
fn grasp_of(k: f64) -> Vec<Vec<f64>> {
    (0..6)
        .map(|t| {
            (0..34)
                .map(|j| (k + 0.1 * t as f64 + 0.01 * j as f64).sin())
                .collect()
        })
        .collect()
}

/// Predictions of `e` over a grasp: every mean and variance.
fn predictions(e: &mut Expert, grasp: &[Vec<f64>]) -> Vec<f64> {
    let model = e.model_mut();
    model.reset_window();
    let mut mean = vec![0.0; 34];
    let mut out = Vec::new();
    for o in grasp {
        model.push(o);
        let var = model.predict(&mut mean);
        out.extend(mean.iter().copied().chain([var]));
    }
    model.reset_window();
    out
}

#[test]
fn an_expert_without_its_training_state_predicts_the_same_and_learns_once_it_is_back() {
    for precision in [Precision::F64, Precision::F32] {
        let mut reg = ExpertRegistry::new(small_config());
        reg.set_prediction_precision(precision).unwrap();
        reg.get_or_create("cup").unwrap();
        for k in [0.0, 0.3, 0.6] {
            reg.experts_mut()[0].learn_grasp(&grasp_of(k)).unwrap();
        }
        let mut kept = reg.experts()[0].clone();
        let saved = kept.to_bytes();
        reg.release_training_state("cup").unwrap();
        let probe = grasp_of(0.45);
        let e = &mut reg.experts_mut()[0];
        assert!(!e.has_training_state());
        let bits = |v: Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(predictions(e, &probe)),
            bits(predictions(&mut kept, &probe))
        );
        let ((p, t, o), (kp, kt, ko)) = (e.memory_bytes(), kept.memory_bytes());
        // Single precision keeps neither the basis nor alpha (their copies hold what they give).
        assert_eq!(o, ko);
        assert_eq!(
            p < kp,
            precision == Precision::F32,
            "prediction {p} of {kp}"
        );
        assert!(p <= kp && t == 0 && kt > 0, "training {t} of {kt}");

        // It refuses what needs the training state, changing nothing.
        let err = e.learn_grasp(&probe).unwrap_err().to_string();
        assert!(err.contains("training state is in its model file"), "{err}");
        let other = match precision {
            Precision::F64 => Precision::F32,
            Precision::F32 => Precision::F64,
        };
        assert!(matches!(
            reg.set_prediction_precision(other),
            Err(RegistryError::TrainingStateReleased(l)) if l == "cup"
        ));
        assert_eq!(reg.prediction_precision(), precision);
        let mut copy = reg.experts()[0].clone();
        assert!(
            matches!(
                ExpertRegistry::new(small_config()).insert(copy.clone()),
                Err(RegistryError::TrainingStateReleased(_))
            ) == (precision != Precision::F64)
        );

        // Not the same expert: another grasp count, or another model.
        let mut more = Expert::from_bytes(&saved).unwrap();
        more.learn_grasp(&probe).unwrap();
        let err = copy.restore_training_state(more).unwrap_err();
        assert!(matches!(err, RegistryError::NotTheSameExpert(_)), "{err}");
        let mut moved = Expert::from_bytes(&saved).unwrap();
        moved.grasps_learned -= 1;
        moved.learn_grasp(&grasp_of(0.9)).unwrap();
        assert!(copy.restore_training_state(moved).is_err());
        assert!(!copy.has_training_state());

        // Back from its bytes, it learns as the expert that kept it.
        reg.restore_training_state(Expert::from_bytes(&saved).unwrap())
            .unwrap();
        let e = &mut reg.experts_mut()[0];
        assert!(e.has_training_state());
        e.learn_grasp(&probe).unwrap();
        kept.learn_grasp(&probe).unwrap();
        assert_eq!(e.to_bytes(), kept.to_bytes());
        assert_eq!(
            bits(predictions(e, &probe)),
            bits(predictions(&mut kept, &probe))
        );
    }
}
