//! The recursive ARD kernel of STORK-GP (paper eq. 14) and its derivatives (eq. 15-16).
//!
//! A window state holds `tau` slots of a `D`-dimensional input, newest first: slot `j` occupies
//! `x[j * D .. (j + 1) * D]`. The recursion runs from the oldest slot to the newest.

use super::params::StorkConfig;
use nalgebra::DMatrix;

/// The recursive automatic-relevance-determination kernel over window states.
#[derive(Debug, Clone, PartialEq)]
pub struct RecursiveArdKernel {
    dim: usize,
    tau: usize,
    /// `1 / (2 l_i^2)` per input dimension.
    half_inv_l2: Vec<f64>,
    length_scales: Vec<f64>,
    rho: f64,
    inv_rho2: f64,
    signal_variance: f64,
}

impl RecursiveArdKernel {
    /// Builds the kernel from a checked configuration.
    pub fn new(cfg: &StorkConfig) -> Self {
        let length_scales = cfg.length_scales().to_vec();
        Self {
            dim: cfg.input_dim(),
            tau: cfg.tau(),
            half_inv_l2: length_scales.iter().map(|l| 0.5 / (l * l)).collect(),
            length_scales,
            rho: cfg.rho(),
            inv_rho2: 1.0 / (cfg.rho() * cfg.rho()),
            signal_variance: cfg.signal_variance(),
        }
    }

    /// Length of a window state, `tau * D`.
    pub fn state_len(&self) -> usize {
        self.tau * self.dim
    }

    /// `k(x, x)`: every slot factor is 1, so it equals the signal variance.
    pub fn self_value(&self) -> f64 {
        self.signal_variance
    }

    /// Half the ARD-weighted squared distance of one slot, `(x - z)^T M (x - z) / 2`.
    fn slot_half_distance(&self, x: &[f64], z: &[f64]) -> f64 {
        x.iter()
            .zip(z)
            .zip(&self.half_inv_l2)
            .map(|((a, b), w)| {
                let t = a - b;
                w * t * t
            })
            .sum()
    }

    /// One step of the recursion (eq. 14): `K <- exp(-d/2) * exp((K - 1) / rho^2)`.
    #[inline(always)]
    fn recursion_step(&self, half_distance: f64, k_prev: f64) -> f64 {
        (-half_distance + (k_prev - 1.0) * self.inv_rho2).exp()
    }

    /// The kernel value `k(x, z) = sf2 * K` between two window states (paper eq. 14).
    pub fn eval(&self, x: &[f64], z: &[f64]) -> f64 {
        debug_assert_eq!(x.len(), self.state_len());
        debug_assert_eq!(z.len(), self.state_len());
        let mut k = 1.0;
        for j in (0..self.tau).rev() {
            let s = j * self.dim..(j + 1) * self.dim;
            k = self.recursion_step(self.slot_half_distance(&x[s.clone()], &z[s]), k);
        }
        self.signal_variance * k
    }

    /// The kernel value with its derivatives (paper eq. 15-16).
    ///
    /// Writes `dk/dl_i` for each input dimension into `d_length` (length D) and returns
    /// `(k, dk/drho, dk/dsf2)`. For a shared length scale, `dk/dl` is the sum of `d_length`.
    pub fn eval_with_gradients(
        &self,
        x: &[f64],
        z: &[f64],
        d_length: &mut [f64],
    ) -> (f64, f64, f64) {
        debug_assert_eq!(d_length.len(), self.dim);
        d_length.fill(0.0);
        let mut k = 1.0;
        let mut d_rho = 0.0;
        for j in (0..self.tau).rev() {
            let s = j * self.dim..(j + 1) * self.dim;
            let (xs, zs) = (&x[s.clone()], &z[s]);
            let k_prev = k;
            k = self.recursion_step(self.slot_half_distance(xs, zs), k_prev);
            // eq. 15: dK/dl_i = K (beta_i / l_i^3 + dK_prev/dl_i / rho^2)
            for (i, g) in d_length.iter_mut().enumerate() {
                let beta = (xs[i] - zs[i]).powi(2);
                let l = self.length_scales[i];
                *g = k * (beta / (l * l * l) + *g * self.inv_rho2);
            }
            // eq. 16: dK/drho = K (-2 (K_prev - 1) / rho^3 + dK_prev/drho / rho^2)
            d_rho = k * (-2.0 * (k_prev - 1.0) / self.rho.powi(3) + d_rho * self.inv_rho2);
        }
        for g in d_length.iter_mut() {
            *g *= self.signal_variance;
        }
        (self.signal_variance * k, self.signal_variance * d_rho, k)
    }

    /// The kernel vector `out[j] = k(x, b_j)` for the first `n` basis vectors.
    ///
    /// `basis` stores one basis vector per row (column `slot * D + i` is contiguous over basis
    /// vectors, so the inner loops vectorise); `scratch` needs at least `n` entries. Allocates
    /// nothing.
    pub fn vector_into(
        &self,
        x: &[f64],
        basis: &DMatrix<f64>,
        n: usize,
        scratch: &mut [f64],
        out: &mut [f64],
    ) {
        debug_assert_eq!(x.len(), self.state_len());
        debug_assert_eq!(basis.ncols(), self.state_len());
        let out = &mut out[..n];
        let dist = &mut scratch[..n];
        out.fill(1.0);
        for j in (0..self.tau).rev() {
            dist.fill(0.0);
            for i in 0..self.dim {
                let c = j * self.dim + i;
                let xv = x[c];
                let w = self.half_inv_l2[i];
                let col = &basis.as_slice()[c * basis.nrows()..c * basis.nrows() + n];
                for (d, b) in dist.iter_mut().zip(col) {
                    let t = xv - b;
                    *d += w * t * t;
                }
            }
            for (k, d) in out.iter_mut().zip(dist.iter()) {
                *k = self.recursion_step(*d, *k);
            }
        }
        for k in out.iter_mut() {
            *k *= self.signal_variance;
        }
    }
}
