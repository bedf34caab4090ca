//! The recursive Bayes filter of STORK-TC (paper eq. 17-18), in log space: a uniform prior at
//! grasp start, then at every step each class's posterior is multiplied by how well its expert
//! predicted the new observation, and renormalised with log-sum-exp.

/// Log density of an observation under one expert's prediction (paper eq. 18): independent
/// Gaussians per output with the expert's shared variance,
/// `sum_k log N(o_k; y_k, v) = -1/2 sum_k [ln(2 pi v) + (o_k - y_k)^2 / v]`.
pub fn gaussian_log_likelihood(observation: &[f64], mean: &[f64], variance: f64) -> f64 {
    debug_assert_eq!(observation.len(), mean.len());
    let sq: f64 = observation
        .iter()
        .zip(mean)
        .map(|(o, y)| (o - y) * (o - y))
        .sum();
    -0.5 * (observation.len() as f64 * (std::f64::consts::TAU * variance).ln() + sq / variance)
}

/// Eq. 18 with a variance per output: `sum_k log N(o_k; y_k, v + r_k)`, where `r_k` adds to
/// the expert's shared predictive variance `v` (e.g. its measured per-output error).
pub fn gaussian_log_likelihood_per_output(
    observation: &[f64],
    mean: &[f64],
    variance: f64,
    extra: &[f64],
) -> f64 {
    debug_assert!(observation.len() == mean.len() && mean.len() == extra.len());
    let mut sum = 0.0;
    for ((o, y), r) in observation.iter().zip(mean).zip(extra) {
        let v = variance + r;
        sum += (std::f64::consts::TAU * v).ln() + (o - y) * (o - y) / v;
    }
    -0.5 * sum
}

/// The per-output density of a one-step error (docs/algorithm.md §6.1): Gaussian (eq. 18) or
/// Student's t with `dof` degrees of freedom, whose heavy tails let one output that a grasp
/// throws far off cost a few nats instead of its squared error over the variance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputDensity {
    dof: f64,
    /// `ln Gamma((dof + 1) / 2) - ln Gamma(dof / 2) - ln(dof pi) / 2`.
    constant: f64,
}

impl OutputDensity {
    /// The Gaussian of eq. 18.
    pub const GAUSSIAN: Self = Self {
        dof: f64::INFINITY,
        constant: 0.0,
    };

    /// Student's t with `dof` degrees of freedom (`f64::INFINITY`: the Gaussian).
    ///
    /// # Panics
    /// If `dof` is not positive.
    pub fn student_t(dof: f64) -> Self {
        assert!(dof > 0.0, "degrees of freedom must be positive, got {dof}");
        if dof.is_infinite() {
            return Self::GAUSSIAN;
        }
        let constant = ln_gamma((dof + 1.0) / 2.0)
            - ln_gamma(dof / 2.0)
            - 0.5 * (dof * std::f64::consts::PI).ln();
        Self { dof, constant }
    }

    /// The degrees of freedom (infinite for the Gaussian).
    pub fn dof(&self) -> f64 {
        self.dof
    }

    /// `sum_k log p(o_k - y_k)` with scale `v + r_k` per output: for the Gaussian
    /// [`gaussian_log_likelihood_per_output`]; for Student's t,
    /// `sum_k [c - ln(s_k) / 2 - (dof + 1) / 2 ln(1 + e_k^2 / (dof s_k))]`, `s_k = v + r_k`.
    pub fn log_likelihood(
        &self,
        observation: &[f64],
        mean: &[f64],
        variance: f64,
        extra: &[f64],
    ) -> f64 {
        if self.dof.is_infinite() {
            return gaussian_log_likelihood_per_output(observation, mean, variance, extra);
        }
        debug_assert!(observation.len() == mean.len() && mean.len() == extra.len());
        let half = 0.5 * (self.dof + 1.0);
        let mut sum = 0.0;
        for ((o, y), r) in observation.iter().zip(mean).zip(extra) {
            let s = variance + r;
            let e = o - y;
            sum += 0.5 * s.ln() + half * (e * e / (self.dof * s)).ln_1p();
        }
        observation.len() as f64 * self.constant - sum
    }

    /// An upper bound of [`log_likelihood`](Self::log_likelihood)`(observation, mean, v,
    /// extra)` over every shared variance `v >= floor`, as computed (a relative `1e-9` above
    /// the exact maximum covers the rounding of both). Both densities of an error `e` peak
    /// where the scale equals `e^2` and fall away from it, so each output's largest value is at
    /// scale `max(e_k^2, floor + r_k)`; without extra variances the Gaussian's outputs share
    /// the scale, whose best value `max(floor, mean_k e_k^2)` is taken instead (one logarithm,
    /// and a tighter bound).
    pub fn log_likelihood_bound(
        &self,
        observation: &[f64],
        mean: &[f64],
        floor: f64,
        extra: &[f64],
    ) -> f64 {
        debug_assert!(observation.len() == mean.len() && mean.len() == extra.len());
        let errors = observation.iter().zip(mean).map(|(o, y)| (o - y) * (o - y));
        self.bound_of_squared_errors(errors, floor, extra)
    }

    /// [`log_likelihood_bound`](Self::log_likelihood_bound) with a mean of 0 on every output.
    pub fn log_likelihood_bound_at_zero_mean(
        &self,
        observation: &[f64],
        floor: f64,
        extra: &[f64],
    ) -> f64 {
        debug_assert!(observation.len() == extra.len());
        self.bound_of_squared_errors(observation.iter().map(|o| o * o), floor, extra)
    }

    /// The bound of [`log_likelihood_bound`](Self::log_likelihood_bound) from the squared
    /// errors, one per output of `extra`.
    fn bound_of_squared_errors(
        &self,
        errors: impl Iterator<Item = f64>,
        floor: f64,
        extra: &[f64],
    ) -> f64 {
        let outputs = extra.len() as f64;
        let exact = if self.dof.is_infinite() && extra.iter().all(|&r| r == 0.0) {
            let mean_e2 = errors.sum::<f64>() / outputs;
            let s = mean_e2.max(floor);
            -0.5 * outputs * ((std::f64::consts::TAU * s).ln() + mean_e2 / s)
        } else if self.dof.is_infinite() {
            let terms = errors.zip(extra).map(|(e2, r)| {
                let s = (floor + r).max(e2);
                (std::f64::consts::TAU * s).ln() + e2 / s
            });
            -0.5 * terms.sum::<f64>()
        } else {
            let half = 0.5 * (self.dof + 1.0);
            let terms = errors.zip(extra).map(|(e2, r)| {
                let s = (floor + r).max(e2);
                0.5 * s.ln() + half * (e2 / (self.dof * s)).ln_1p()
            });
            outputs * self.constant - terms.sum::<f64>()
        };
        exact + 1e-9 * (outputs + exact.abs())
    }
}

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms; relative error below 1e-13).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Gamma(x) Gamma(1 - x) = pi / sin(pi x).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let series = G[1..]
        .iter()
        .enumerate()
        .fold(G[0], |acc, (i, g)| acc + g / (x + i as f64 + 1.0));
    0.5 * std::f64::consts::TAU.ln() + (x + 0.5) * t.ln() - t + series.ln()
}

/// `ln sum_i exp(x_i)`, stable for large magnitudes; `-inf` for an empty slice or all `-inf`.
pub fn log_sum_exp(x: &[f64]) -> f64 {
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + x.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// Posterior over classes for one grasp, updated per step.
#[derive(Clone, Debug, Default)]
pub struct BayesFilter {
    log_posterior: Vec<f64>,
    posterior: Vec<f64>,
    cumulative: Vec<f64>,
    updates: u32,
    skipped: u32,
}

impl BayesFilter {
    /// An empty filter (no classes).
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a grasp over `n_classes` classes: uniform prior, zero cumulative log-likelihoods.
    /// Keeps its buffers' memory.
    pub fn reset(&mut self, n_classes: usize) {
        let uniform = 1.0 / n_classes as f64;
        self.log_posterior.clear();
        self.log_posterior.resize(n_classes, uniform.ln());
        self.posterior.clear();
        self.posterior.resize(n_classes, uniform);
        self.cumulative.clear();
        self.cumulative.resize(n_classes, 0.0);
        self.updates = 0;
        self.skipped = 0;
    }

    /// Starts a grasp over `log_prior.len()` hypotheses with the prior `exp(log_prior)`
    /// (normalised here), zero cumulative log-likelihoods. Keeps its buffers' memory.
    pub fn reset_with_log_prior(&mut self, log_prior: &[f64]) {
        let z = log_sum_exp(log_prior);
        self.log_posterior.clear();
        self.log_posterior.extend(log_prior.iter().map(|l| l - z));
        self.posterior.clear();
        self.posterior
            .extend(self.log_posterior.iter().map(|l| l.exp()));
        self.cumulative.clear();
        self.cumulative.resize(log_prior.len(), 0.0);
        self.updates = 0;
        self.skipped = 0;
    }

    /// One step of eq. 17: `log p(c | o_1..t+1) = log p(c | o_1..t) + log p(o_t+1 | m_c) - log Z`.
    /// A step in which no class gives a finite likelihood (or any gives NaN) carries no
    /// information: it is skipped and counted, and the posterior stays as it was.
    ///
    /// # Panics
    /// If `log_likelihoods` does not have one value per class.
    pub fn update(&mut self, log_likelihoods: &[f64]) -> bool {
        self.update_tempered(log_likelihoods, 1.0)
    }

    /// [`update`](Self::update) with the step's log-likelihoods divided by `temperature` in the
    /// posterior (eq. 17 with a tempered likelihood: `temperature` > 1 counts each step as less
    /// evidence, for outputs that are not independent). The cumulative log-likelihoods stay
    /// untempered. `temperature` 1 is eq. 17 itself.
    ///
    /// # Panics
    /// If `log_likelihoods` does not have one value per class.
    pub fn update_tempered(&mut self, log_likelihoods: &[f64], temperature: f64) -> bool {
        assert_eq!(log_likelihoods.len(), self.log_posterior.len());
        let usable = log_likelihoods.iter().any(|l| l.is_finite())
            && !log_likelihoods
                .iter()
                .any(|l| l.is_nan() || *l == f64::INFINITY);
        if !usable {
            self.skipped += 1;
            return false;
        }
        for ((lp, c), &l) in self
            .log_posterior
            .iter_mut()
            .zip(&mut self.cumulative)
            .zip(log_likelihoods)
        {
            *lp += l / temperature;
            *c += l;
        }
        self.normalise();
        self.updates += 1;
        true
    }

    /// Replaces hypothesis `h`'s cumulative log-likelihood with `cumulative` and moves its log
    /// posterior by the difference over `temperature`, then renormalises: for a hypothesis
    /// whose steps were counted at a bound and are now known exactly.
    ///
    /// # Panics
    /// If `h` is not a hypothesis.
    pub fn correct(&mut self, h: usize, cumulative: f64, temperature: f64) {
        self.correct_unnormalised(h, cumulative, temperature);
        self.normalise();
    }

    /// [`correct`](Self::correct) without renormalising: the differences of the log
    /// posteriors are right, their sum is not until [`normalise`](Self::normalise).
    pub(crate) fn correct_unnormalised(&mut self, h: usize, cumulative: f64, temperature: f64) {
        let delta = cumulative - self.cumulative[h];
        self.cumulative[h] = cumulative;
        self.log_posterior[h] += delta / temperature;
    }

    /// Brings the log posterior back to a distribution: shifted so that its largest entry is
    /// 0, then less its log-sum-exp.
    pub(crate) fn normalise(&mut self) {
        // Shift so that the largest is 0 first: near -1e308 the normaliser would absorb the
        // differences and every class would get probability 1.
        let max = self
            .log_posterior
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            self.log_posterior.iter_mut().for_each(|lp| *lp -= max);
        }
        let z = log_sum_exp(&self.log_posterior);
        for (lp, p) in self.log_posterior.iter_mut().zip(&mut self.posterior) {
            *lp -= z;
            *p = lp.exp();
        }
    }

    /// Posterior probabilities, one per class, summing to 1.
    pub fn posterior(&self) -> &[f64] {
        &self.posterior
    }

    /// Log posterior probabilities.
    pub fn log_posterior(&self) -> &[f64] {
        &self.log_posterior
    }

    /// Per-class sum of the step log-likelihoods of this grasp.
    pub fn cumulative_log_likelihoods(&self) -> &[f64] {
        &self.cumulative
    }

    /// Steps applied since the grasp started.
    pub fn updates(&self) -> u32 {
        self.updates
    }

    /// Steps skipped as uninformative since the grasp started.
    pub fn skipped(&self) -> u32 {
        self.skipped
    }

    /// The most probable hypothesis and its probability (`None` without hypotheses). Ties go
    /// to the lower index.
    pub fn best(&self) -> Option<(usize, f64)> {
        most_probable(&self.posterior)
    }
}

/// The index and value of the largest of `probabilities` (`None` for none); ties go to the
/// lower index.
pub fn most_probable(probabilities: &[f64]) -> Option<(usize, f64)> {
    probabilities
        .iter()
        .copied()
        .enumerate()
        .fold(None, |best, (i, p)| match best {
            Some((_, bp)) if bp >= p => best,
            _ => Some((i, p)),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_matches_a_direct_density() {
        let (o, y, v) = ([1.0, -2.0], [0.5, -1.0], 0.3);
        let direct: f64 = o
            .iter()
            .zip(&y)
            .map(|(o, y): (&f64, &f64)| {
                (-(o - y).powi(2) / (2.0 * v)).exp() / (std::f64::consts::TAU * v).sqrt()
            })
            .product();
        assert!((gaussian_log_likelihood(&o, &y, v) - direct.ln()).abs() < 1e-13);
    }

    #[test]
    fn per_output_variance_reduces_to_the_shared_one() {
        let (o, y) = ([1.0, -2.0, 0.5], [0.5, -1.0, 0.0]);
        let shared = gaussian_log_likelihood(&o, &y, 0.3);
        let per = gaussian_log_likelihood_per_output(&o, &y, 0.1, &[0.2; 3]);
        assert!((shared - per).abs() < 1e-13);
        let direct: f64 = [(1.0f64, 0.5f64, 0.4f64), (-2.0, -1.0, 0.6), (0.5, 0.0, 1.1)]
            .iter()
            .map(|&(o, y, v)| {
                ((-(o - y).powi(2) / (2.0 * v)).exp() / (std::f64::consts::TAU * v).sqrt()).ln()
            })
            .sum();
        let per = gaussian_log_likelihood_per_output(&o, &y, 0.1, &[0.3, 0.5, 1.0]);
        assert!((per - direct).abs() < 1e-13);
    }

    #[test]
    fn huge_log_likelihoods_still_give_a_distribution() {
        // Log-likelihoods near -1e308 (a message_to_observation fuzz seed): without the shift
        // the normaliser absorbs their differences and every class gets probability 1.
        let mut f = BayesFilter::new();
        f.reset(2);
        assert!(f.update(&[-1e308, -1e308]));
        assert_eq!(f.posterior(), &[0.5, 0.5]);
        assert!(f.update(&[-1.7e308, -1e308]));
        assert_eq!(f.posterior(), &[0.0, 1.0]);
        assert!(f.update(&[-1e308, -1e308]));
        assert_eq!(f.posterior().iter().sum::<f64>(), 1.0);
    }

    #[test]
    fn posterior_matches_direct_bayes_on_a_tiny_case() {
        // Two steps over three classes, densities small enough that direct products are exact.
        let steps = [[-1.0, -2.0, -0.5], [-3.0, -0.1, -0.7]];
        let mut f = BayesFilter::new();
        f.reset(3);
        for s in &steps {
            assert!(f.update(s));
        }
        let joint: Vec<f64> = (0..3).map(|c| (steps[0][c] + steps[1][c]).exp()).collect();
        let total: f64 = joint.iter().sum();
        for c in 0..3 {
            assert!((f.posterior()[c] - joint[c] / total).abs() < 1e-15);
            assert_eq!(f.cumulative_log_likelihoods()[c], steps[0][c] + steps[1][c]);
        }
        assert!((f.posterior().iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert_eq!(f.best(), Some((2, f.posterior()[2])));
    }

    #[test]
    fn tempering_divides_the_evidence_not_the_record() {
        let mut f = BayesFilter::new();
        f.reset(2);
        f.update_tempered(&[-1.0, -3.0], 2.0);
        let direct = 1.0 / (1.0 + (-1.0f64).exp()); // exp(-0.5) / (exp(-0.5) + exp(-1.5))
        assert!((f.posterior()[0] - direct).abs() < 1e-15);
        assert_eq!(f.cumulative_log_likelihoods(), &[-1.0, -3.0]);
    }

    #[test]
    fn a_correction_is_as_if_the_steps_had_been_exact() {
        let (steps, temperature) = ([[-1.0, -2.0, -0.5], [-3.0, -0.1, -0.7]], 2.0);
        let mut exact = BayesFilter::new();
        exact.reset(3);
        let mut bounded = exact.clone();
        for s in &steps {
            exact.update_tempered(s, temperature);
            // Class 0 counted at a bound of 0 per step.
            bounded.update_tempered(&[0.0, s[1], s[2]], temperature);
        }
        bounded.correct(0, -4.0, temperature);
        assert_eq!(
            bounded.cumulative_log_likelihoods(),
            exact.cumulative_log_likelihoods()
        );
        for (a, b) in bounded.posterior().iter().zip(exact.posterior()) {
            assert!((a - b).abs() < 1e-15, "{a} {b}");
        }
    }

    #[test]
    fn no_underflow_with_huge_log_likelihoods() {
        let mut f = BayesFilter::new();
        f.reset(2);
        for _ in 0..100 {
            f.update(&[-1e5, -1e5 - 3.0]);
        }
        // The log-odds are 300 nats: the second class's posterior, about 5e-131, is far above
        // the smallest double and must come out, not underflow to 0.
        let p = f.posterior();
        assert!(p[1] > 0.0, "the posterior underflowed: {p:?}");
        assert!((p[1].ln() + 300.0).abs() < 1e-9, "{p:?}");
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn uninformative_steps_are_skipped() {
        let mut f = BayesFilter::new();
        f.reset(2);
        assert!(!f.update(&[f64::NEG_INFINITY, f64::NEG_INFINITY]));
        assert!(!f.update(&[f64::NAN, -1.0]));
        assert_eq!((f.updates(), f.skipped()), (0, 2));
        assert_eq!(f.posterior(), &[0.5, 0.5]);
        assert!(f.update(&[f64::NEG_INFINITY, -1.0]));
        assert_eq!(f.posterior(), &[0.0, 1.0]);
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
    }

    #[test]
    fn ln_gamma_matches_known_values() {
        let pi = std::f64::consts::PI;
        for (x, want) in [
            (1.0, 0.0),
            (2.0, 0.0),
            (0.5, 0.5 * pi.ln()),
            (5.0, 24f64.ln()),
            (0.25, 1.288_022_524_698_077_5),
            (10.5, 13.940_625_219_403_763),
        ] {
            assert!((ln_gamma(x) - want).abs() < 1e-12, "ln_gamma({x})");
        }
    }

    #[test]
    fn student_t_density_is_normalised_and_tends_to_the_gaussian() {
        // Cauchy (dof 1) of scale 1 at 0: 1 / pi; at 1: 1 / (2 pi).
        let t1 = OutputDensity::student_t(1.0);
        let pi = std::f64::consts::PI;
        assert!((t1.log_likelihood(&[0.0], &[0.0], 1.0, &[0.0]) + pi.ln()).abs() < 1e-12);
        assert!((t1.log_likelihood(&[1.0], &[0.0], 0.5, &[0.5]) + (2.0 * pi).ln()).abs() < 1e-12);
        // Integrates to 1 (dof 3, scale 2), by the trapezoid rule on [-400, 400].
        let t3 = OutputDensity::student_t(3.0);
        let h = 0.01;
        let mass: f64 = (-40_000..=40_000)
            .map(|i| (t3.log_likelihood(&[i as f64 * h], &[0.0], 2.0, &[0.0])).exp() * h)
            .sum();
        assert!((mass - 1.0).abs() < 1e-4, "{mass}");
        // A large dof is close to the Gaussian; an infinite one is the Gaussian.
        let (o, y, x) = ([0.3, -1.0], [0.0, 0.5], [0.1, 0.0]);
        let g = gaussian_log_likelihood_per_output(&o, &y, 0.4, &x);
        let big = OutputDensity::student_t(1e7).log_likelihood(&o, &y, 0.4, &x);
        assert!((g - big).abs() < 1e-5, "{g} {big}");
        assert_eq!(
            OutputDensity::student_t(f64::INFINITY),
            OutputDensity::GAUSSIAN
        );
        assert_eq!(OutputDensity::GAUSSIAN.log_likelihood(&o, &y, 0.4, &x), g);
        // Heavy tails: an error of 100 scales costs the Cauchy ~9 nats, the Gaussian 5000.
        let far = t1.log_likelihood(&[100.0], &[0.0], 1.0, &[0.0]);
        assert!(far > -11.0 && gaussian_log_likelihood(&[100.0], &[0.0], 1.0) < -4999.0);
    }
}
