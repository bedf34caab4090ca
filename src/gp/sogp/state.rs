//! The learned state of a [`SparseOnlineGp`] as plain rows for snapshots, and its matrices as
//! dense blocks for tests and diagnostics.

use super::{Health, SparseOnlineGp};
use crate::gp::packed::SymPacked;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

impl SparseOnlineGp {
    /// The learned state, row-major, for snapshots.
    ///
    /// # Panics
    /// Once the training state is released.
    pub(crate) fn export(&self) -> GpState {
        self.need_training_state("a snapshot");
        let n = self.n;
        let row_major_sym = |m: &SymPacked| (0..n * n).map(|t| m.get(t / n, t % n)).collect();
        let row_major = |m: &DMatrix<f64>, cols: usize| {
            let mut v = Vec::with_capacity(n * cols);
            for i in 0..n {
                for c in 0..cols {
                    v.push(m[(i, c)]);
                }
            }
            v
        };
        GpState {
            n,
            basis: (0..n)
                .flat_map(|i| (0..self.basis.len()).map(move |c| self.basis.get(i, c)))
                .collect(),
            alpha: row_major(&self.alpha, self.outputs),
            s: row_major_sym(&self.s),
            q: row_major_sym(&self.q),
            health: self.health,
        }
    }

    /// Restores a state produced by [`SparseOnlineGp::export`] of a model with the same config.
    pub(crate) fn import(&mut self, st: &GpState) -> Result<(), String> {
        let n = st.n;
        let len = self.basis.len();
        if n > self.capacity {
            return Err(format!(
                "{n} basis vectors exceed the capacity {}",
                self.capacity
            ));
        }
        let checks = [
            ("basis", st.basis.len(), n * len),
            ("alpha", st.alpha.len(), n * self.outputs),
            ("s", st.s.len(), n * n),
            ("q", st.q.len(), n * n),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(format!("`{name}` has {got} values, expected {want}"));
            }
        }
        let all = st.basis.iter().chain(&st.alpha).chain(&st.s).chain(&st.q);
        if let Some(v) = all.into_iter().find(|v| !v.is_finite()) {
            return Err(format!("model holds a non-finite value ({v})"));
        }
        for i in 0..n {
            self.basis.set(i, &st.basis[i * len..(i + 1) * len]);
            for p in 0..self.outputs {
                self.alpha[(i, p)] = st.alpha[i * self.outputs + p];
            }
            for j in i..n {
                self.s.set(i, j, st.s[i * n + j]);
                self.q.set(i, j, st.q[i * n + j]);
            }
        }
        self.n = n;
        self.health = st.health;
        self.c_fresh = false;
        self.changes.mark_all();
        self.refresh_predictor();
        Ok(())
    }

    /// The active `n x n` block of `C` (as `S - Q`), for tests and diagnostics.
    pub fn c_matrix(&self) -> DMatrix<f64> {
        let n = self.n;
        self.s.to_dense(n) - self.q.to_dense(n)
    }

    /// The active `n x n` block of `Q`, for tests and diagnostics.
    pub fn q_matrix(&self) -> DMatrix<f64> {
        self.q.to_dense(self.n)
    }

    /// The active `n x n` block of `S = C + Q`, for tests and diagnostics.
    pub fn s_matrix(&self) -> DMatrix<f64> {
        self.s.to_dense(self.n)
    }

    /// The active `n x P` block of alpha, for tests and diagnostics.
    pub fn alpha_matrix(&self) -> DMatrix<f64> {
        self.alpha.view((0, 0), (self.n, self.outputs)).into_owned()
    }
}

/// The learned state of a [`SparseOnlineGp`], row-major, for snapshots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct GpState {
    pub n: usize,
    pub basis: Vec<f64>,
    pub alpha: Vec<f64>,
    pub s: Vec<f64>,
    pub q: Vec<f64>,
    pub health: Health,
}
