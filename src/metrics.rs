//! Error metrics of the regression benchmarks (docs/algorithm.md §4).

/// The number of steps N of two `N x P` arrays; `None` below the 2 steps a variance needs.
fn steps(pred: &[f64], target: &[f64], p: usize) -> Option<usize> {
    assert_eq!(
        pred.len(),
        target.len(),
        "prediction and target lengths differ"
    );
    assert!(
        p > 0 && target.len().is_multiple_of(p),
        "length is not a multiple of P"
    );
    let n = target.len() / p;
    (n >= 2).then_some(n)
}

/// Mean normalised absolute error:
/// `(1/N) sum_t sqrt((1/P) sum_d e_td^2 / var_d(y))`, with the sample variance (N - 1) of
/// each target dimension. `pred` and `target` are `N x P`, row-major. A constant target
/// dimension (zero variance) is skipped in the normalisation.
///
/// # Panics
/// If the lengths differ or are not a multiple of `p`.
pub fn mnae(pred: &[f64], target: &[f64], p: usize) -> f64 {
    let Some(n) = steps(pred, target, p) else {
        return f64::NAN;
    };
    let var: Vec<f64> = (0..p)
        .map(|d| {
            let mean = (0..n).map(|t| target[t * p + d]).sum::<f64>() / n as f64;
            (0..n)
                .map(|t| (target[t * p + d] - mean).powi(2))
                .sum::<f64>()
                / (n - 1) as f64
        })
        .collect();
    let total: f64 = (0..n)
        .map(|t| {
            let s: f64 = (0..p)
                .filter(|&d| var[d] > 0.0)
                .map(|d| (pred[t * p + d] - target[t * p + d]).powi(2) / var[d])
                .sum();
            (s / p as f64).sqrt()
        })
        .sum();
    total / n as f64
}

/// Root mean squared error: `sqrt(sum_t mean_d e_td^2 / (N - 1))`.
///
/// # Panics
/// If the lengths differ or are not a multiple of `p`.
pub fn rmse(pred: &[f64], target: &[f64], p: usize) -> f64 {
    let Some(n) = steps(pred, target, p) else {
        return f64::NAN;
    };
    let total: f64 = (0..n)
        .map(|t| {
            (0..p)
                .map(|d| (pred[t * p + d] - target[t * p + d]).powi(2))
                .sum::<f64>()
                / p as f64
        })
        .sum();
    (total / (n - 1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_single_output() {
        // targets 1, 2, 3: mean 2, sample variance 1; errors 0.5, -1, 0.
        let target = [1.0, 2.0, 3.0];
        let pred = [1.5, 1.0, 3.0];
        assert!((mnae(&pred, &target, 1) - (0.5 + 1.0 + 0.0) / 3.0).abs() < 1e-15);
        assert!((rmse(&pred, &target, 1) - ((0.25 + 1.0) / 2.0f64).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn hand_computed_two_outputs() {
        // dim 0: 0, 2 (var 2); dim 1: 0, 4 (var 8); errors (1, 2) then (0, 0).
        let target = [0.0, 0.0, 2.0, 4.0];
        let pred = [1.0, 2.0, 2.0, 4.0];
        let first = ((1.0 / 2.0 + 4.0 / 8.0) / 2.0f64).sqrt();
        assert!((mnae(&pred, &target, 2) - first / 2.0).abs() < 1e-15);
        assert!((rmse(&pred, &target, 2) - ((1.0 + 4.0) / 2.0f64).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn perfect_prediction_is_zero() {
        let t = [0.3, -1.0, 2.0, 0.1];
        assert_eq!(mnae(&t, &t, 2), 0.0);
        assert_eq!(rmse(&t, &t, 1), 0.0);
        assert!(mnae(&t[..2], &t[..2], 2).is_nan());
    }
}
