//! Fuzz body: the expert model file loader (`stork::model_file`: header, length, CRC-32, hand
//! layout) and the expert and STORK-GP snapshot decoders behind it. Each input is tried four
//! ways: as a whole file; its payload (the bytes after a header, or all of them) framed with a
//! valid CRC, as it is and after the iCub hand's layout record, so that mutations reach the
//! layout and the expert decoders; as a whole file read for prediction only; and as a bare
//! STORK-GP snapshot. Whatever loads is then used as the node would: re-saved, inserted into a
//! classifier, run through a grasp and taught one (or, read for prediction only, refused).

use stork::classifier::{ClassifyError, Expert, RegistryError, StorkTc};
use stork::config::Config;
use stork::gp::{Precision, StorkGp};
use stork::model_file::{decode, decode_for_prediction, encode, frame, hand_record, MAGIC};
use stork::tactile::{HandLayout, Observation};

/// Header bytes of an expert file: magic, version, length, CRC-32.
const HEADER_LEN: usize = 24;

/// Runs one input; panics only if the library breaks a rule it promises.
pub fn run(data: &[u8]) {
    let icub = HandLayout::icub();
    if let Ok(expert) = decode(data, &icub) {
        use_expert(expert);
    }
    if let Ok(expert) = decode_for_prediction(&mut &data[..], data.len() as u64, &icub) {
        use_released(expert);
    }
    let payload = if data.starts_with(MAGIC) && data.len() >= HEADER_LEN {
        &data[HEADER_LEN..]
    } else {
        data
    };
    let mut with_layout = hand_record(&icub);
    with_layout.extend_from_slice(payload);
    for framed in [frame(payload), frame(&with_layout)] {
        match decode(&framed, &icub) {
            Ok(expert) => use_expert(expert),
            Err(e) => {
                let e = e.to_string();
                assert!(
                    e.contains("payload") || e.contains("hand profile"),
                    "framed: {e}"
                )
            }
        }
    }
    if let Ok(model) = StorkGp::from_bytes(payload) {
        use_model(model);
    }
}

fn use_expert(expert: Expert) {
    let bytes = expert.to_bytes();
    let again = Expert::from_bytes(&bytes).expect("a saved expert loads");
    assert_eq!(
        again.to_bytes(),
        bytes,
        "saving is a fixed point of loading"
    );
    let icub = HandLayout::icub();
    let file = encode(&expert, &icub);
    let back = decode(&file, &icub).expect("an encoded expert decodes");
    assert_eq!(back.name(), expert.name());
    let mut released = decode_for_prediction(&mut &file[..], file.len() as u64, &icub)
        .expect("an encoded expert reads for prediction");
    let mut single = expert.model().clone();
    single.set_prediction_precision(Precision::F32);
    assert_eq!(
        predictions(released.model_mut()),
        predictions(&mut single),
        "read for prediction, it predicts as the expert in single precision"
    );
    use_model(expert.model().clone());
    let template = Config::from_yaml("expert: {capacity: 8, tau: 2}")
        .expect("the harness's configuration is valid")
        .expert()
        .clone();
    let cfg = Config::from_yaml("").expect("defaults are valid");
    let mut tc = StorkTc::new(template, cfg.decision());
    let name = expert.name().to_string();
    if tc.insert_expert(expert).is_err() {
        return;
    }
    tc.start_grasp().expect("no grasp is in progress");
    for o in observations() {
        let step = tc.observe(&o).expect("a finite observation is classified");
        assert!(step.step > 0);
        let p = tc.class_posterior();
        assert_eq!(p.len(), 1);
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)), "posterior {p:?}");
        let total = p[0] + tc.new_probability();
        assert!((total - 1.0).abs() < 1e-9, "posterior sums to {total}");
    }
    let (decision, record) = tc.end_grasp().expect("a grasp is in progress");
    assert!(decision.confidence.is_finite(), "{decision:?}");
    match tc.learn(&name, &record) {
        Ok(_) | Err(ClassifyError::Registry(RegistryError::NonFiniteModel(_))) => {}
        Err(e) => panic!("a loaded class learns its grasp: {e}"),
    }
    // Whatever learning did, the node can save the expert and load it again.
    let saved = encode(&tc.registry().experts()[0], &icub);
    decode(&saved, &icub).expect("a learned expert's file loads");
}

/// An expert read for prediction only: it classifies, and refuses to learn.
fn use_released(expert: Expert) {
    assert!(!expert.has_training_state());
    let cfg = Config::from_yaml("").expect("defaults are valid");
    let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    tc.set_prediction_precision(Precision::F32)
        .expect("an empty classifier takes any precision");
    let name = expert.name().to_string();
    if tc.insert_expert(expert).is_err() {
        return;
    }
    tc.start_grasp().expect("no grasp is in progress");
    for o in observations() {
        tc.observe(&o).expect("a finite observation is classified");
        let total = tc.class_posterior()[0] + tc.new_probability();
        assert!((total - 1.0).abs() < 1e-9, "posterior sums to {total}");
    }
    let (_, record) = tc.end_grasp().expect("a grasp is in progress");
    match tc.learn(&name, &record) {
        Err(ClassifyError::Registry(RegistryError::TrainingStateReleased(_))) => {}
        other => panic!("an expert without its training state learned: {other:?}"),
    }
}

/// Every mean and variance (as bits) of `model` over three windows of observations.
fn predictions(model: &mut StorkGp) -> Vec<u64> {
    let (d, p) = (model.config().input_dim(), model.config().output_dim());
    let mut mean = vec![0.0; p];
    let mut out = Vec::new();
    model.reset_window();
    for k in 0..3 {
        model.push(&vec![k as f64 * 0.5; d]);
        let var = model.predict(&mut mean);
        out.extend(mean.iter().chain([&var]).map(|v| v.to_bits()));
    }
    model.reset_window();
    out
}

fn use_model(mut model: StorkGp) {
    let (d, p) = (model.config().input_dim(), model.config().output_dim());
    let mut mean = vec![0.0; p];
    for k in 0..3 {
        model.push(&vec![k as f64 * 0.5; d]);
        model.predict(&mut mean);
        model.train(&vec![1.0 - k as f64; p]);
    }
    // Trained directly (not through an expert, which refuses such a grasp), a model with
    // extreme parameters can overflow; its snapshot loads exactly when it is finite.
    let bytes = model.to_bytes();
    match StorkGp::from_bytes(&bytes) {
        Ok(again) => {
            assert!(model.is_finite());
            assert_eq!(again.to_bytes(), bytes);
        }
        Err(e) => assert!(!model.is_finite(), "a finite model does not load: {e}"),
    }
}

/// Three observations of a short grasp.
fn observations() -> [Observation; 3] {
    let ramp = (0..34).map(f64::from).collect();
    [vec![0.0; 34], vec![1.0; 34], ramp]
}
