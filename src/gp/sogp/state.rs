//! The learned state of a [`SparseOnlineGp`] as plain rows for snapshots, its matrices as dense
//! blocks for tests and diagnostics, and its training state released and accounted for.

use super::precision::Predictor;
use super::{Health, SparseOnlineGp};
use crate::gp::basis::BasisSet;
use crate::gp::packed::SymPacked;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

impl SparseOnlineGp {
    /// Whether it holds its training state, `S` and `Q` (see
    /// [`release_training_state`](Self::release_training_state)).
    pub fn has_training_state(&self) -> bool {
        !self.s.is_empty()
    }

    /// Frees `S` and `Q`, the training state, keeping everything predictions read (the
    /// prediction's copy is brought up to date first): it predicts as before, bit for bit, but
    /// can no longer train, change its prediction's precision or be written as a snapshot. With
    /// single-precision predictions the basis and `alpha` go too (the copy holds what they
    /// give), and the distinct inputs keep no room to grow. A model restored from its snapshot
    /// has them all again.
    pub fn release_training_state(&mut self) {
        if !self.has_training_state() {
            return;
        }
        self.refresh_predictor();
        self.s = SymPacked::new(0);
        self.q = SymPacked::new(0);
        // Single-precision predictions read neither the basis nor `alpha`, only their copies
        // (the basis as its distinct inputs, which then need no room to grow).
        if let Predictor::F32 { inputs, .. } = &mut self.predictor {
            inputs.shrink_to_rows();
            self.basis = BasisSet::new(0, self.basis.len());
            self.alpha = DMatrix::zeros(0, self.outputs);
        }
    }

    /// Bytes of its buffers: `(prediction, training)`, what it needs to predict (the basis,
    /// `alpha`, the prediction's copy, the scratch) and what only training needs (`S` and `Q`,
    /// none once released). Fixed by the capacity, not by the basis vectors held.
    pub fn memory_bytes(&self) -> (usize, usize) {
        let f64s = |n: usize| n * std::mem::size_of::<f64>();
        let sc = &self.scratch;
        let scratch = f64s(sc.k.len() + sc.v.len() + sc.e.len() + sc.col.len() + sc.qcol.len())
            + f64s(sc.mean.len() + sc.qv.len() + sc.kernel.len())
            + sc.k32.len() * std::mem::size_of::<f32>();
        let predictor = match &self.predictor {
            Predictor::F64 { c, inputs } => c.bytes() + inputs.as_ref().map_or(0, |i| i.bytes()),
            Predictor::F32 { c, alpha, inputs } => {
                c.bytes() + alpha.len() * std::mem::size_of::<f32>() + inputs.bytes()
            }
        };
        let prediction = self.basis.bytes() + f64s(self.alpha.len()) + predictor + scratch;
        (prediction, self.s.bytes() + self.q.bytes())
    }

    /// Panics unless it holds its training state (`what` needs it).
    pub(super) fn need_training_state(&self, what: &str) {
        assert!(
            self.has_training_state(),
            "{what} needs the training state (S and Q), which was released: restore the model \
             from its snapshot first"
        );
    }

    /// Whether `other` predicts as this model does, bit for bit, from any window: the same
    /// basis, `alpha` and prediction's copy over the basis vectors held (the training state is
    /// not compared).
    pub fn predicts_as(&self, other: &Self) -> bool {
        let (n, stride) = (self.n, self.capacity + 1);
        let active = |a: &[f32], b: &[f32]| {
            a.chunks(stride)
                .zip(b.chunks(stride))
                .all(|(x, y)| x[..n] == y[..n])
        };
        let same_copy = match (&self.predictor, &other.predictor) {
            (Predictor::F64 { c: a, .. }, Predictor::F64 { c: b, .. }) => {
                a.active(n) == b.active(n)
            }
            (
                Predictor::F32 {
                    c: a,
                    alpha: x,
                    inputs: i,
                },
                Predictor::F32 {
                    c: b,
                    alpha: y,
                    inputs: j,
                },
            ) => a.active(n) == b.active(n) && active(x, y) && i.same_as(j),
            _ => false,
        };
        // What both hold of the basis and `alpha` (a released single-precision model neither).
        let len = self.basis.len();
        let held = |m: &Self| m.basis.slots() >= n && m.alpha.nrows() >= n;
        let same_learned = !held(self)
            || !held(other)
            || ((0..n).all(|i| (0..len).all(|c| self.basis.get(i, c) == other.basis.get(i, c)))
                && self.alpha.rows(0, n) == other.alpha.rows(0, n));
        n == other.n
            && self.noise.to_bits() == other.noise.to_bits()
            && (self.outputs, self.capacity, len)
                == (other.outputs, other.capacity, other.basis.len())
            && self.c_fresh
            && other.c_fresh
            && same_copy
            && same_learned
    }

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
