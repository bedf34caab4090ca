//! Unit tests of the observations: moments, conventions, normalisation, differencing, profiles.
use super::*;

fn icub_slice(encoder: f64, taxel: impl Fn(usize) -> f64) -> RawSlice {
    RawSlice {
        encoders: vec![encoder; 9],
        taxels: vec![(0..ICUB_TAXELS).map(&taxel).collect(); 5],
    }
}

fn icub() -> FeatureExtractor {
    FeatureExtractor::new(HandProfile::icub(TaxelConvention::DATASET), None, false)
}

#[test]
fn moments_of_a_hand_computed_case() {
    // p = 1..=12: mean 6.5, sum of squared deviations 143, symmetric so skewness 0.
    let p: Vec<f64> = (1..=12).map(f64::from).collect();
    let m = moments(&p);
    assert!((m[0] - 6.5).abs() < 1e-15);
    assert!((m[1] - (143.0f64 / 11.0).sqrt()).abs() < 1e-14);
    assert!(m[2].abs() < 1e-15);
    assert_eq!((m[3], m[4]), (12.0, 1.0));
}

#[test]
fn skewness_is_population_and_equal_values_give_zero() {
    // Eleven zeros and one 12: mean 1, m2 = (11 + 121) / 12 = 11, m3 = (-11 + 1331) / 12 = 110.
    let mut p = [0.0; 12];
    p[0] = 12.0;
    let m = moments(&p);
    assert!((m[2] - 110.0 / 11.0f64.powf(1.5)).abs() < 1e-12);
    assert_eq!(moments(&[240.0; 12]), [240.0, 0.0, 0.0, 240.0, 240.0]);
}

#[test]
fn patches_of_one_and_two_taxels() {
    assert_eq!(moments(&[7.0]), [7.0, 0.0, 0.0, 7.0, 7.0]);
    let m = moments(&[1.0, 3.0]);
    assert_eq!((m[0], m[2], m[3], m[4]), (2.0, 0.0, 3.0, 1.0));
    assert!((m[1] - 2f64.sqrt()).abs() < 1e-15);
}

#[test]
fn differenced_mode_starts_at_zero() {
    let slice = |shift: f64| icub_slice(10.0 + shift, |i| 240.0 - i as f64 - shift);
    let mut fx = FeatureExtractor::new(HandProfile::icub(TaxelConvention::DATASET), None, true);
    fx.start_grasp();
    assert_eq!(fx.observe(&slice(0.0)).unwrap(), vec![0.0; ICUB_OBS_DIM]);
    let o = fx.observe(&slice(2.0)).unwrap();
    assert_eq!(o[0], 2.0);
    assert_eq!(o[9], 2.0); // thumb mean pressure rose by 2
    assert_eq!(o[10], 0.0); // its spread did not change
}

#[test]
fn conventions_and_errors() {
    assert_eq!(TaxelConvention::DATASET.pressure(240.0), 15.0);
    assert_eq!(TaxelConvention::Compensated.pressure(15.0), 15.0);
    let mut slice = icub_slice(0.0, |_| 240.0);
    slice.taxels[2][7] = f64::NAN;
    let mut fx = icub();
    let err = fx.observe(&slice).unwrap_err().to_string();
    assert!(err.contains("taxel 7 of patch middle"), "{err}");
    slice.taxels[2][7] = 1.0;
    slice.encoders[4] = f64::INFINITY;
    let err = fx.observe(&slice).unwrap_err().to_string();
    assert!(err.contains("encoder 4 is inf"), "{err}");
    slice.encoders[4] = 0.0;
    slice.taxels[1].pop();
    let err = fx.observe(&slice).unwrap_err().to_string();
    assert_eq!(
        err,
        "taxels of patch index: the hand profile icub_right_hand expects 12, got 11"
    );
    slice.taxels.pop();
    let err = fx.observe(&slice).unwrap_err().to_string();
    assert!(err.contains("patches: the hand profile icub_right_hand expects 5, got 4"));
}

#[test]
fn normalisation_maps_ranges() {
    let n = Normalisation {
        encoder_range: [0.0, 100.0],
        pressure_range: [0.0, 200.0],
    };
    let slice = icub_slice(50.0, |i| 255.0 - (i + 1) as f64 * 10.0);
    let profile = HandProfile::icub(TaxelConvention::DATASET);
    let mut fx = FeatureExtractor::new(profile.clone(), Some(n), false);
    let o = fx.observe(&slice).unwrap();
    assert_eq!(o[0], 0.5);
    assert!((o[9] - 65.0 / 200.0).abs() < 1e-15);
    assert_eq!(o[9 + 3], 120.0 / 200.0);
    assert_eq!(profile.feature_names().len(), ICUB_OBS_DIM);
    assert_eq!(profile.feature_names()[10], "thumb_std");
}

fn patch(name: &str, taxels: usize, convention: TaxelConvention) -> Patch {
    Patch::new(name, taxels, convention)
}

#[test]
fn any_hand_per_patch_conventions_and_no_joints() {
    // A gripper: two pads, one inverted 4-taxel and one compensated 1-taxel, no joints.
    let pads = vec![
        patch("left", 4, TaxelConvention::DATASET),
        patch("right", 1, TaxelConvention::Compensated),
    ];
    let profile = HandProfile::new("gripper", vec![], pads).unwrap();
    assert_eq!(profile.obs_dim(), 10);
    let mut fx = FeatureExtractor::new(profile.clone(), None, false);
    let slice = RawSlice {
        encoders: vec![],
        taxels: vec![vec![255.0, 254.0, 253.0, 252.0], vec![9.0]],
    };
    let o = fx.observe(&slice).unwrap();
    assert_eq!(o[0], 1.5); // pressures 0, 1, 2, 3
    assert_eq!(&o[5..], &[9.0, 0.0, 0.0, 9.0, 9.0]);
    assert_eq!(fx.peak_pressure(&slice.taxels), 9.0);
    let layout = profile.layout();
    assert_eq!(
        layout.to_string(),
        "gripper (0 joints, 10 values; patches left 4, right 1)"
    );
    assert_eq!(layout.obs_dim(), 10);
}

#[test]
fn profiles_are_checked() {
    let inv = TaxelConvention::DATASET;
    let err = |j: Vec<&str>, p: Vec<Patch>| {
        let joints = j.into_iter().map(String::from).collect();
        HandProfile::new("h", joints, p).unwrap_err().to_string()
    };
    assert!(err(vec![], vec![]).contains("at least one joint or one patch"));
    assert!(err(vec!["a", "a"], vec![]).contains("joint \"a\" is listed twice"));
    assert!(err(vec![""], vec![]).contains("joint name 1 is empty"));
    let two = vec![patch("p", 3, inv), patch("p", 3, inv)];
    assert!(err(vec![], two).contains("patch \"p\" is listed twice"));
    assert!(err(vec![], vec![patch("q", 0, inv)]).contains("patch \"q\" has 0 taxels"));
    assert!(HandProfile::new(" ", vec!["a".into()], vec![]).is_err());
}

#[test]
fn smaller_hands_are_selected_from_icub_slices() {
    let inv = TaxelConvention::DATASET;
    let joints = ["r_thumb_oppose", "r_index_distal"]
        .map(String::from)
        .to_vec();
    let profile = HandProfile::new("two", joints, vec![patch("middle", 12, inv)]).unwrap();
    let sel = IcubSelection::new(&profile).unwrap();
    let mut icub = icub_slice(0.0, |i| i as f64);
    icub.encoders = (0..9).map(f64::from).collect();
    icub.taxels[2] = vec![100.0; 12];
    let s = sel.select(&icub);
    assert_eq!(s.encoders, [1.0, 5.0]);
    assert_eq!(s.taxels, vec![vec![100.0; 12]]);
    let bad = HandProfile::new("x", vec!["wrist".into()], vec![]).unwrap();
    let e = IcubSelection::new(&bad).unwrap_err().to_string();
    assert!(e.contains("joint \"wrist\" is not one of"), "{e}");
    let bad = HandProfile::new("x", vec![], vec![patch("thumb", 16, inv)]).unwrap();
    let e = IcubSelection::new(&bad).unwrap_err().to_string();
    assert!(e.contains("patch \"thumb\" has 16 taxels"), "{e}");
}
