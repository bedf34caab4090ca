//! Limited-memory BFGS minimisation (Nocedal and Wright, Algorithm 7.4 and 7.5) with a
//! backtracking Armijo line search, for the hyper-parameter fits.

/// Settings of [`minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LbfgsOptions {
    /// Number of correction pairs kept.
    pub memory: usize,
    /// Maximum number of iterations (line searches).
    pub max_iter: usize,
    /// Stop when the largest gradient component is below this.
    pub grad_tol: f64,
    /// Stop when an iteration improves `f` by less than this, relative to `max(|f|, 1)`.
    pub f_tol: f64,
}

impl Default for LbfgsOptions {
    fn default() -> Self {
        Self {
            memory: 7,
            max_iter: 100,
            grad_tol: 1e-6,
            f_tol: 1e-10,
        }
    }
}

/// What [`minimize`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct LbfgsResult {
    /// The best point.
    pub x: Vec<f64>,
    /// `f` there.
    pub f: f64,
    /// Iterations done.
    pub iterations: usize,
    /// Function (and gradient) evaluations.
    pub evaluations: usize,
    /// Whether a stopping test (gradient or progress) was met, rather than the iteration limit
    /// or a failed line search.
    pub converged: bool,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The two-loop recursion: `H g` for the inverse-Hessian approximation of the stored pairs.
fn two_loop(g: &[f64], pairs: &[(Vec<f64>, Vec<f64>, f64)]) -> Vec<f64> {
    let mut q = g.to_vec();
    let mut alphas = vec![0.0; pairs.len()];
    for (i, (s, y, rho)) in pairs.iter().enumerate().rev() {
        alphas[i] = rho * dot(s, &q);
        for (qj, yj) in q.iter_mut().zip(y) {
            *qj -= alphas[i] * yj;
        }
    }
    if let Some((s, y, _)) = pairs.last() {
        let gamma = dot(s, y) / dot(y, y);
        q.iter_mut().for_each(|v| *v *= gamma);
    }
    for (i, (s, y, rho)) in pairs.iter().enumerate() {
        let beta = rho * dot(y, &q);
        for (qj, sj) in q.iter_mut().zip(s) {
            *qj += (alphas[i] - beta) * sj;
        }
    }
    q
}

/// Minimises `f`, which returns the value at `x` and writes the gradient into its second
/// argument. A non-finite value counts as "worse" and makes the line search step back.
pub fn minimize(
    mut f: impl FnMut(&[f64], &mut [f64]) -> f64,
    x0: &[f64],
    opts: &LbfgsOptions,
) -> LbfgsResult {
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut g = vec![0.0; n];
    let mut fx = f(&x, &mut g);
    let mut evaluations = 1;
    let mut pairs: Vec<(Vec<f64>, Vec<f64>, f64)> = Vec::new();
    let mut converged = false;
    let mut iterations = 0;
    let (mut x_new, mut g_new) = (vec![0.0; n], vec![0.0; n]);
    while iterations < opts.max_iter && fx.is_finite() {
        if g.iter().all(|v| v.abs() < opts.grad_tol) {
            converged = true;
            break;
        }
        let mut dir: Vec<f64> = two_loop(&g, &pairs).iter().map(|v| -v).collect();
        let mut slope = dot(&g, &dir);
        if slope >= 0.0 || !slope.is_finite() {
            // Not a descent direction: restart from steepest descent.
            pairs.clear();
            dir = g.iter().map(|v| -v).collect();
            slope = -dot(&g, &g);
        }
        // First iteration: a step of unit length at most.
        let mut step = if pairs.is_empty() {
            (1.0 / dot(&dir, &dir).sqrt()).min(1.0)
        } else {
            1.0
        };
        let mut accepted = false;
        for _ in 0..40 {
            for i in 0..n {
                x_new[i] = x[i] + step * dir[i];
            }
            let f_new = f(&x_new, &mut g_new);
            evaluations += 1;
            if f_new.is_finite() && f_new <= fx + 1e-4 * step * slope {
                accepted = true;
                let s: Vec<f64> = (0..n).map(|i| x_new[i] - x[i]).collect();
                let y: Vec<f64> = (0..n).map(|i| g_new[i] - g[i]).collect();
                let sy = dot(&s, &y);
                if sy > 1e-12 * dot(&y, &y).sqrt() * dot(&s, &s).sqrt() {
                    pairs.push((s, y, 1.0 / sy));
                    if pairs.len() > opts.memory {
                        pairs.remove(0);
                    }
                }
                let improvement = fx - f_new;
                x.copy_from_slice(&x_new);
                g.copy_from_slice(&g_new);
                fx = f_new;
                if improvement <= opts.f_tol * fx.abs().max(1.0) {
                    converged = true;
                }
                break;
            }
            step *= 0.5;
        }
        iterations += 1;
        if !accepted || converged {
            converged |= !accepted && g.iter().all(|v| v.abs() < opts.grad_tol);
            break;
        }
    }
    LbfgsResult {
        x,
        f: fx,
        iterations,
        evaluations,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_rosenbrock() {
        let rosen = |x: &[f64], g: &mut [f64]| {
            let (a, b) = (x[0], x[1]);
            g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
            g[1] = 200.0 * (b - a * a);
            (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
        };
        let opts = LbfgsOptions {
            max_iter: 500,
            ..Default::default()
        };
        let r = minimize(rosen, &[-1.2, 1.0], &opts);
        assert!(r.converged, "{r:?}");
        assert!(
            (r.x[0] - 1.0).abs() < 1e-4 && (r.x[1] - 1.0).abs() < 1e-4,
            "{r:?}"
        );
    }

    #[test]
    fn steps_back_from_non_finite_values() {
        // f = x - ln x is undefined for x <= 0; minimum at 1.
        let f = |x: &[f64], g: &mut [f64]| {
            g[0] = 1.0 - 1.0 / x[0];
            if x[0] > 0.0 {
                x[0] - x[0].ln()
            } else {
                f64::NAN
            }
        };
        let r = minimize(f, &[5.0], &LbfgsOptions::default());
        assert!((r.x[0] - 1.0).abs() < 1e-5, "{r:?}");
    }
}
