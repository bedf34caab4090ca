//! Echo-state-network baselines of the paper's Table I: a fixed random reservoir read out by
//! recursive least squares (RLS-ESN), or feeding a sparse online GP (OESGP).
//!
//! Reservoir update (leaky, tanh): `s <- (1 - a) s + a tanh(W s + V u + b)`, with `W` a sparse
//! random matrix scaled to the requested spectral radius, `V` and `b` uniform in
//! `[-input_scaling, input_scaling]` and `[-bias_scaling, bias_scaling]`.

use super::BenchError;
use crate::rng::SplitMix64;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Hyper-parameters of a fixed random reservoir.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReservoirParams {
    /// Number of neurons (the paper: 100).
    pub neurons: usize,
    /// Spectral radius of the recurrent weights (the paper: 0.99).
    pub spectral_radius: f64,
    /// Fraction of non-zero recurrent weights, in (0, 1].
    pub connectivity: f64,
    /// Half-width of the uniform input weights.
    pub input_scaling: f64,
    /// Half-width of the uniform biases.
    pub bias_scaling: f64,
    /// Leak rate `a` in (0, 1]; 1 is the plain (non-leaky) update.
    pub leak: f64,
    /// Seed of the random weights.
    pub seed: u64,
}

impl ReservoirParams {
    /// The paper's reservoir (100 neurons, spectral radius 0.99) with the given input scaling.
    pub fn paper(input_scaling: f64) -> Self {
        Self {
            neurons: 100,
            spectral_radius: 0.99,
            connectivity: 0.1,
            input_scaling,
            bias_scaling: 0.0,
            leak: 1.0,
            seed: 2012,
        }
    }

    fn check(&self) -> Result<(), BenchError> {
        let rule = |ok: bool, field: &'static str, rule: &'static str, value: f64| {
            if ok {
                Ok(())
            } else {
                Err(BenchError::Param { field, rule, value })
            }
        };
        rule(
            self.neurons >= 1,
            "neurons",
            "at least 1",
            self.neurons as f64,
        )?;
        let sr = self.spectral_radius;
        rule(
            sr.is_finite() && sr > 0.0,
            "spectral_radius",
            "finite and > 0",
            sr,
        )?;
        let c = self.connectivity;
        rule(c > 0.0 && c <= 1.0, "connectivity", "in (0, 1]", c)?;
        let s = self.input_scaling;
        rule(
            s.is_finite() && s >= 0.0,
            "input_scaling",
            "finite and >= 0",
            s,
        )?;
        let b = self.bias_scaling;
        rule(
            b.is_finite() && b >= 0.0,
            "bias_scaling",
            "finite and >= 0",
            b,
        )?;
        rule(
            self.leak > 0.0 && self.leak <= 1.0,
            "leak",
            "in (0, 1]",
            self.leak,
        )
    }
}

/// A fixed random reservoir and its current state.
#[derive(Debug, Clone)]
pub struct Reservoir {
    w: DMatrix<f64>,
    v: DMatrix<f64>,
    bias: DVector<f64>,
    leak: f64,
    state: DVector<f64>,
    pre: DVector<f64>,
}

impl Reservoir {
    /// Draws the weights for inputs of dimension `input_dim`; the state starts at zero.
    pub fn new(p: &ReservoirParams, input_dim: usize) -> Result<Self, BenchError> {
        p.check()?;
        let n = p.neurons;
        let mut rng = SplitMix64::new(p.seed);
        let mut w = DMatrix::from_fn(n, n, |_, _| {
            let keep = rng.uniform() < p.connectivity;
            let value = rng.uniform_in(-1.0, 1.0);
            if keep {
                value
            } else {
                0.0
            }
        });
        let radius = spectral_radius(&w);
        if radius > 0.0 {
            w *= p.spectral_radius / radius;
        }
        let v = DMatrix::from_fn(n, input_dim, |_, _| {
            rng.uniform_in(-p.input_scaling, p.input_scaling)
        });
        let bias = DVector::from_fn(n, |_, _| rng.uniform_in(-p.bias_scaling, p.bias_scaling));
        Ok(Self {
            w,
            v,
            bias,
            leak: p.leak,
            state: DVector::zeros(n),
            pre: DVector::zeros(n),
        })
    }

    /// Number of neurons.
    pub fn neurons(&self) -> usize {
        self.state.len()
    }

    /// The recurrent weights.
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.w
    }

    /// Advances the state with input `u`: `s <- (1 - a) s + a tanh(W s + V u + b)`.
    pub fn push(&mut self, u: &[f64]) {
        self.pre.copy_from(&self.bias);
        self.pre.gemv(1.0, &self.w, &self.state, 1.0);
        for (j, uj) in u.iter().enumerate() {
            self.pre.axpy(*uj, &self.v.column(j), 1.0);
        }
        let a = self.leak;
        for (s, p) in self.state.iter_mut().zip(self.pre.iter()) {
            *s = (1.0 - a) * *s + a * p.tanh();
        }
    }

    /// The current state.
    pub fn state(&self) -> &[f64] {
        self.state.as_slice()
    }
}

/// Largest eigenvalue modulus of a square matrix.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max)
}

/// Hyper-parameters of the recursive-least-squares readout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RlsParams {
    /// Forgetting factor lambda in (0, 1]; 1 keeps every past error.
    pub forgetting: f64,
    /// Initial inverse correlation `P_0 = I / delta`; delta > 0 acts as a ridge prior.
    pub delta: f64,
}

/// Recursive least squares (exponentially weighted) for `y = w^T z`.
///
/// Per sample: `g = P z / (lambda + z^T P z)`, `w <- w + g (y - w^T z)^T`,
/// `P <- (P - g z^T P) / lambda`.
#[derive(Debug, Clone)]
pub struct Rls {
    w: DMatrix<f64>,
    p: DMatrix<f64>,
    lambda: f64,
    pz: DVector<f64>,
    err: DVector<f64>,
}

impl Rls {
    /// A readout from `features` values to `outputs` values, weights zero.
    pub fn new(p: &RlsParams, features: usize, outputs: usize) -> Result<Self, BenchError> {
        let l = p.forgetting;
        if !(l > 0.0 && l <= 1.0) {
            return Err(BenchError::Param {
                field: "forgetting",
                rule: "in (0, 1]",
                value: l,
            });
        }
        if !(p.delta.is_finite() && p.delta > 0.0) {
            return Err(BenchError::Param {
                field: "delta",
                rule: "finite and > 0",
                value: p.delta,
            });
        }
        Ok(Self {
            w: DMatrix::zeros(features, outputs),
            p: DMatrix::identity(features, features) / p.delta,
            lambda: l,
            pz: DVector::zeros(features),
            err: DVector::zeros(outputs),
        })
    }

    /// `w^T z` into `out`.
    pub fn predict(&self, z: &DVector<f64>, out: &mut [f64]) {
        for (o, col) in out.iter_mut().zip(self.w.column_iter()) {
            *o = col.dot(z);
        }
    }

    /// One RLS update with features `z` and target `y`.
    pub fn update(&mut self, z: &DVector<f64>, y: &[f64]) {
        self.pz.gemv(1.0, &self.p, z, 0.0);
        let denom = self.lambda + z.dot(&self.pz);
        if !(denom.is_finite() && denom > 0.0) {
            log::warn!("RLS update skipped: z^T P z + lambda = {denom}");
            return;
        }
        for (e, (yv, col)) in self.err.iter_mut().zip(y.iter().zip(self.w.column_iter())) {
            *e = yv - col.dot(z);
        }
        // w += g e^T with g = P z / denom
        self.w.ger(1.0 / denom, &self.pz, &self.err, 1.0);
        // P = (P - P z z^T P / denom) / lambda (P symmetric, so P z = (z^T P)^T)
        self.p.ger(-1.0 / denom, &self.pz, &self.pz, 1.0);
        if self.lambda < 1.0 {
            self.p /= self.lambda;
        }
    }
}

/// The readout features of a reservoir: `[s; u; 1]`.
fn features(state: &[f64], u: &[f64], z: &mut DVector<f64>) {
    let n = state.len();
    z.as_mut_slice()[..n].copy_from_slice(state);
    z.as_mut_slice()[n..n + u.len()].copy_from_slice(u);
    z[n + u.len()] = 1.0;
}

/// RLS-ESN: a reservoir read out linearly from `[s; u; 1]`, trained by RLS.
#[derive(Debug, Clone)]
pub struct RlsEsn {
    reservoir: Reservoir,
    rls: Rls,
    z: DVector<f64>,
}

impl RlsEsn {
    /// A model for `input_dim` inputs and `output_dim` outputs.
    pub fn new(
        reservoir: &ReservoirParams,
        rls: &RlsParams,
        input_dim: usize,
        output_dim: usize,
    ) -> Result<Self, BenchError> {
        let f = reservoir.neurons + input_dim + 1;
        Ok(Self {
            reservoir: Reservoir::new(reservoir, input_dim)?,
            rls: Rls::new(rls, f, output_dim)?,
            z: DVector::zeros(f),
        })
    }

    /// Pushes `u` through the reservoir and predicts the next target into `mean`.
    pub fn push_predict(&mut self, u: &[f64], mean: &mut [f64]) {
        self.reservoir.push(u);
        features(self.reservoir.state(), u, &mut self.z);
        self.rls.predict(&self.z, mean);
    }

    /// Trains the readout on target `y` for the last pushed input.
    pub fn train(&mut self, y: &[f64]) {
        self.rls.update(&self.z, y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservoir_has_the_requested_spectral_radius() {
        let r = Reservoir::new(&ReservoirParams::paper(0.5), 1).unwrap();
        assert!((spectral_radius(r.weights()) - 0.99).abs() < 1e-9);
        assert_eq!(r.neurons(), 100);
    }

    #[test]
    fn rls_recovers_a_linear_map() {
        let mut rls = Rls::new(
            &RlsParams {
                forgetting: 1.0,
                delta: 1e-6,
            },
            3,
            1,
        )
        .unwrap();
        let mut g = SplitMix64::new(1);
        for _ in 0..50 {
            let z = DVector::from_fn(3, |_, _| g.normal());
            let y = 2.0 * z[0] - z[1] + 0.5 * z[2];
            rls.update(&z, &[y]);
        }
        let mut out = [0.0];
        rls.predict(&DVector::from_vec(vec![1.0, 1.0, 1.0]), &mut out);
        assert!((out[0] - 1.5).abs() < 1e-6, "{}", out[0]);
    }

    #[test]
    fn bad_parameters_name_the_rule() {
        let mut p = ReservoirParams::paper(0.5);
        p.leak = 0.0;
        let e = Reservoir::new(&p, 1).unwrap_err();
        assert_eq!(e.to_string(), "`leak` must be in (0, 1], got 0");
    }
}
