//! Model snapshots: round trip, and clear errors for damaged or foreign bytes.

mod common;

use stork::gp::{SnapshotError, StorkGp, SNAPSHOT_FORMAT_VERSION};

#[test]
fn round_trip_predicts_bit_identically() {
    let mut model = common::trained_model(common::tactile_params(30), 50, 3);
    let mut loaded = StorkGp::from_bytes(&model.to_bytes()).unwrap();
    assert_eq!(loaded.n_basis(), model.n_basis());
    assert_eq!(loaded.state(), model.state());
    let mut s = common::Stream::new(5);
    let (mut u, mut y) = (vec![0.0; 34], vec![0.0; 34]);
    let (mut ma, mut mb) = (vec![0.0; 34], vec![0.0; 34]);
    for _ in 0..20 {
        s.fill(&mut u);
        s.fill(&mut y);
        model.push(&u);
        loaded.push(&u);
        assert_eq!(
            model.predict(&mut ma).to_bits(),
            loaded.predict(&mut mb).to_bits()
        );
        assert_eq!(ma, mb);
        assert_eq!(model.train(&y), loaded.train(&y));
    }
}

#[test]
fn truncated_snapshot_is_a_decode_error() {
    let bytes = common::trained_model(common::tactile_params(10), 20, 1).to_bytes();
    for cut in [0, 1, 10, bytes.len() / 2, bytes.len() - 1] {
        let err = StorkGp::from_bytes(&bytes[..cut]).unwrap_err();
        assert!(
            matches!(err, SnapshotError::Decode(_)),
            "cut at {cut}: {err}"
        );
    }
}

#[test]
fn other_format_version_is_named() {
    let mut bytes = common::trained_model(common::tactile_params(10), 20, 1).to_bytes();
    // postcard writes small integers as one byte.
    assert_eq!(bytes[0] as u32, SNAPSHOT_FORMAT_VERSION);
    bytes[0] = 9;
    let err = StorkGp::from_bytes(&bytes).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("model snapshot has format version 9, this build reads version {SNAPSHOT_FORMAT_VERSION}")
    );
}

#[test]
fn bit_flips_never_panic_and_never_load_non_finite_models() {
    let bytes = common::trained_model(common::tactile_params(5), 10, 2).to_bytes();
    let (mut loaded, mut refused) = (0, 0);
    for i in 0..bytes.len() {
        for bit in [0, 3, 7] {
            let mut b = bytes.clone();
            b[i] ^= 1 << bit;
            let Ok(mut m) = StorkGp::from_bytes(&b) else {
                refused += 1;
                continue;
            };
            loaded += 1;
            {
                let mut mean = vec![0.0; m.config().output_dim()];
                m.push(&vec![0.5; m.config().input_dim()]);
                let var = m.predict(&mut mean);
                assert!(
                    var.is_finite() && var > 0.0,
                    "byte {i} bit {bit}: variance {var}"
                );
                assert!(mean.iter().all(|v| v.is_finite()));
            }
        }
    }
    // A snapshot has no checksum of its own (the model file adds one): flips of the stored
    // values load and must predict finitely; flips of its structure are refused. Both happen.
    assert!(
        loaded > 0 && refused > 0,
        "loaded {loaded}, refused {refused}"
    );
}
