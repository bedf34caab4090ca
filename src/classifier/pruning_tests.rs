//! Unit tests of the step bounds of skipped experts.
use super::*;
use crate::classifier::expert::tests::small_config;
use crate::gp::StorkGp;
use crate::rng::SplitMix64;

#[test]
fn no_step_scores_above_its_bound() {
    let mut rng = SplitMix64::new(9);
    let expert = Expert::new("cup", StorkGp::new(small_config())).unwrap();
    let floor = expert.model().min_predictive_variance();
    let prior = expert.model().prior_variance();
    let densities = [
        OutputDensity::GAUSSIAN,
        OutputDensity::student_t(1.0),
        OutputDensity::student_t(5.0),
    ];
    for density in densities {
        let mut attained = 0;
        for _ in 0..4000 {
            let spread_r = [0.0, 0.1][rng.below(2)];
            let extra: Vec<f64> = (0..34).map(|_| rng.uniform_in(0.0, spread_r)).collect();
            let limits = StepLimits::of(&density, &expert, &extra);
            let mean: Vec<f64> = (0..34).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
            let spread = [0.0, 1e-9, 1e-3, 1.0, 30.0][rng.below(5)];
            let o: Vec<f64> = mean.iter().map(|m| m + spread * rng.normal()).collect();
            let bound = step_bound(&density, &limits, &o, &mean, &extra);
            let variance = floor * (1.0 + [0.0, 1e-6, 1.0, 1e3, 1e6][rng.below(5)]);
            let ll = density.log_likelihood(&o, &mean, variance, &extra);
            assert!(ll <= bound, "{ll} > {bound}, {density:?}");
            // The prediction a model falls back to.
            let zero = vec![0.0; 34];
            let fallback = density.log_likelihood(&o, &zero, prior, &extra);
            assert!(fallback <= bound, "{fallback} > {bound}, {density:?}");
            // Where every output shares the best variance, the bound is reached.
            let e2: Vec<f64> = o
                .iter()
                .zip(&mean)
                .map(|(o, m)| (o - m) * (o - m))
                .collect();
            let best = e2.iter().sum::<f64>() / 34.0;
            if density.dof().is_infinite() && spread_r == 0.0 && best > floor {
                let at_best = density.log_likelihood(&o, &mean, best, &extra);
                let of_mean = density.log_likelihood_bound(&o, &mean, floor, &extra);
                let slack = of_mean - at_best;
                assert!(
                    (0.0..=1e-6 * (1.0 + at_best.abs())).contains(&slack),
                    "{at_best}"
                );
                attained += 1;
            }
        }
        assert!(!density.dof().is_infinite() || attained > 100, "{attained}");
    }
}

#[test]
fn a_far_mean_bounds_far_below_the_peak() {
    let expert = Expert::new("cup", StorkGp::new(small_config())).unwrap();
    let extra = vec![0.0; 34];
    for density in [OutputDensity::GAUSSIAN, OutputDensity::student_t(5.0)] {
        let limits = StepLimits::of(&density, &expert, &extra);
        let mean = vec![0.0; 34];
        let peak = step_bound(&density, &limits, &mean, &mean, &extra);
        let far: Vec<f64> = mean.iter().map(|m| m + 1.0).collect();
        let bound = step_bound(&density, &limits, &far, &mean, &extra);
        // An error of 1 on every output against a variance floor far below it.
        assert!(peak - bound > 34.0, "{peak} {bound}");
    }
}
