//! A [`SparseOnlineGp`] without its training state: released ([`SparseOnlineGp::release_training_state`])
//! or built from the parts of its single-precision copy ([`PredictionParts`], the prediction
//! section of a model file), its memory accounted for and compared with another.

use super::precision::Predictor;
use super::{Health, SparseOnlineGp};
use crate::gp::basis::BasisSet;
use crate::gp::distinct::DistinctInputs;
use crate::gp::packed::SymPacked;
use crate::gp::params::StorkConfig;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// What a model predicts with in single precision, as plain rows: the prediction section of
/// its model file, from which [`SparseOnlineGp::from_prediction_parts`] builds a model that
/// predicts bit for bit as the one it was taken from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct PredictionParts {
    /// Basis vectors.
    pub n: usize,
    /// `C = S - Q` rounded to single precision: the upper triangle of the `n x n` block,
    /// packed by columns.
    pub c: Vec<f32>,
    /// `alpha` rounded to single precision, by output: `n` values each.
    pub alpha: Vec<f32>,
    /// The distinct inputs of the basis, one row of `D` values each.
    pub inputs: Vec<f64>,
    /// For each slot `j` of the window, the row of each basis vector's input there (`n` per
    /// slot).
    pub index: Vec<u32>,
    /// Repair and refusal counters.
    pub health: Health,
}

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
        if let Predictor::F32 { inputs, .. } = &mut self.predictor {
            inputs.shrink_to_rows();
        }
        self.free_training_buffers();
    }

    /// Frees `S` and `Q` and, with single-precision predictions, the basis and `alpha`, which
    /// those predictions read only through their copies (the basis as its distinct inputs).
    fn free_training_buffers(&mut self) {
        self.s = SymPacked::new(0);
        self.q = SymPacked::new(0);
        if let Predictor::F32 { .. } = self.predictor {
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

    /// The parts of its single-precision copy (made at that precision first, if it predicts in
    /// double: that needs the training state).
    ///
    /// # Panics
    /// If it predicts in double precision without its training state.
    pub(crate) fn prediction_parts(&self) -> PredictionParts {
        let single;
        let model = match self.predictor {
            Predictor::F32 { .. } if self.c_fresh => self,
            _ => {
                let mut copy = self.clone();
                copy.set_prediction_precision(super::Precision::F32);
                copy.refresh_predictor();
                single = copy;
                &single
            }
        };
        let Predictor::F32 { c, alpha, inputs } = &model.predictor else {
            unreachable!("a single-precision copy")
        };
        let (n, stride) = (self.n, self.capacity + 1);
        let (rows, index) = inputs.parts();
        PredictionParts {
            n,
            c: c.active(n).to_vec(),
            alpha: alpha
                .chunks(stride)
                .flat_map(|col| col[..n].iter().copied())
                .collect(),
            inputs: rows,
            index,
            health: self.health,
        }
    }

    /// A model of `cfg` without its training state that predicts in single precision from
    /// `parts` (taken by [`prediction_parts`](Self::prediction_parts)), bit for bit as the model
    /// they were taken from. Refused, naming the rule, if the parts do not fit the configuration
    /// or hold a non-finite value.
    pub(crate) fn from_prediction_parts(
        cfg: &StorkConfig,
        parts: &PredictionParts,
    ) -> Result<Self, String> {
        let mut gp = Self::new(cfg);
        let (n, m, p) = (parts.n, gp.capacity + 1, gp.outputs);
        let (dim, tau) = (gp.kernel.dim(), gp.kernel.tau());
        if n > gp.capacity {
            return Err(format!(
                "{n} basis vectors exceed the capacity {}",
                gp.capacity
            ));
        }
        let rows = parts.inputs.len() / dim.max(1);
        let checks = [
            ("c", parts.c.len(), n * (n + 1) / 2),
            ("alpha", parts.alpha.len(), n * p),
            ("inputs", parts.inputs.len(), rows * dim),
            ("index", parts.index.len(), n * tau),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(format!("`{name}` has {got} values, expected {want}"));
            }
        }
        if rows > m * (tau + 1) || parts.index.iter().any(|&r| r as usize >= rows) {
            return Err(format!(
                "{rows} distinct inputs (at most {}) and rows up to {:?} in the index",
                m * (tau + 1),
                parts.index.iter().max()
            ));
        }
        let finite = parts.c.iter().chain(&parts.alpha).all(|v| v.is_finite());
        if !finite || parts.inputs.iter().any(|v| !v.is_finite()) {
            return Err("the prediction's copy holds a non-finite value".to_string());
        }
        let mut c = SymPacked::<f32>::new(m);
        c.active_mut(n).copy_from_slice(&parts.c);
        let mut alpha = vec![0.0f32; m * p];
        for (to, from) in alpha.chunks_mut(m).zip(parts.alpha.chunks(n.max(1))) {
            to[..n].copy_from_slice(&from[..n]);
        }
        let inputs = DistinctInputs::from_parts(m, dim, tau, &parts.inputs, &parts.index, n);
        gp.predictor = Predictor::F32 {
            c,
            alpha,
            inputs: Box::new(inputs),
        };
        gp.free_training_buffers();
        gp.n = n;
        gp.health = parts.health;
        gp.c_fresh = true;
        gp.changes.clear();
        Ok(gp)
    }
}
