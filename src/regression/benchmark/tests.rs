//! Unit tests of the regression benchmark: fitting, refits, a short run.
use super::*;

#[test]
fn refits_fall_after_the_first_fit_and_before_the_end() {
    let r = Refits {
        every: 1000,
        evals: 30,
    };
    assert_eq!(r.at(500, 4000), vec![1000, 2000, 3000]);
    assert_eq!(r.at(1000, 4000), vec![2000, 3000]);
    assert_eq!(r.at(500, 3000), vec![1000, 2000]);
    assert!(r.at(500, 900).is_empty());
    assert!(Refits {
        every: 0,
        evals: 30
    }
    .at(500, 4000)
    .is_empty());
}

#[test]
fn gp_coordinates_close_every_gp_search_space() {
    let table = Problem::HenonIr.generate(600, 1);
    let s = BenchSettings::default();
    for model in [
        ModelKind::StorkGp,
        ModelKind::Sogp,
        ModelKind::SogpWindow,
        ModelKind::Oesgp,
    ] {
        let tun = tunable(Problem::HenonIr, model, &table, &s, Some(2.0));
        let mut x = tun.space.start.clone();
        let n = x.len();
        // Move the GP coordinates, then read them back from the model they build.
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.1 * i as f64;
        }
        let spec = (tun.build)(&x);
        let tail = gp_coordinates(spec.gp_params().unwrap());
        for (a, b) in tail.iter().zip(&x[n - tail.len()..]) {
            assert!((a - b).abs() < 1e-12, "{model:?}: {a} != {b}");
        }
    }
}
