//! The precision of the copy of the model that predictions read ([`Precision`]), and that copy
//! itself ([`Predictor`]): `C = S - Q` in double or single precision, with the distinct inputs
//! of the basis whose distances the kernel vector keeps from one prediction to the next.

use crate::gp::distinct::DistinctInputs;
use crate::gp::kernel::RecursiveArdKernel;
use crate::gp::packed::SymPacked;
use serde::{Deserialize, Serialize};

/// The precision of the copy of the model a prediction reads (see
/// [`SparseOnlineGp::set_prediction_precision`](super::SparseOnlineGp::set_prediction_precision));
/// training always works in double precision.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// `C` and `alpha` as training leaves them: the reference's arithmetic.
    #[default]
    F64,
    /// `C` and `alpha` rounded to single precision: the means' products and sums in double,
    /// the variance's products summed four at a time in single precision (with FMA) before the
    /// longer sums in double, the kernel vector in double in an order of its own:
    /// docs/numerics.md gives the error bound.
    F32,
}

impl Precision {
    /// The setting's value as written: `f64` or `f32`.
    pub fn name(self) -> &'static str {
        match self {
            Self::F64 => "f64",
            Self::F32 => "f32",
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;

    /// `f64` or `f32`.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::F64, Self::F32]
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("must be f64 or f32, got {s:?}"))
    }
}

/// The copy of the model that predictions read, rebuilt from the learned state after training.
#[derive(Debug, Clone)]
pub(super) enum Predictor {
    /// `C = S - Q` (`alpha` is read where training keeps it), and the distinct inputs of the
    /// basis, kept up to date with it from one training step to the next, whose distances the
    /// kernel vector keeps from step to step: where windows have no more slots than an input
    /// has values (`tau <= D`), so that the kept distances (`tau` per row, up to `tau` rows per
    /// basis vector) take no more room than the basis. Inputs of fewer values have their slot
    /// distances computed about as fast as they would be read from the table.
    F64 {
        c: SymPacked,
        inputs: Option<Box<DistinctInputs>>,
    },
    /// `C` and `alpha` (same layout as the learned one) in single precision, and the distinct
    /// inputs of the basis, whose distances the kernel vector keeps from step to step.
    F32 {
        c: SymPacked<f32>,
        alpha: Vec<f32>,
        inputs: Box<DistinctInputs>,
    },
}

impl Predictor {
    /// The double-precision copy for up to `m` basis vectors of `kernel`'s states.
    pub(super) fn exact(m: usize, kernel: &RecursiveArdKernel) -> Self {
        let (dim, tau) = (kernel.dim(), kernel.tau());
        Self::F64 {
            c: SymPacked::new(m),
            inputs: (tau <= dim).then(|| Box::new(DistinctInputs::new(m, dim, tau))),
        }
    }

    /// Whether the copy's values for the first `n` basis vectors are finite.
    pub(super) fn is_finite(&self, n: usize) -> bool {
        match self {
            Self::F64 { c, .. } => c.active(n).iter().all(|v| v.is_finite()),
            Self::F32 { c, alpha, .. } => c
                .active(n)
                .iter()
                .chain(alpha.iter())
                .all(|v| v.is_finite()),
        }
    }

    /// The double-precision `C` when training is asked to keep it current (`keep`); the single
    /// copy is only ever rebuilt by a refresh.
    pub(super) fn kept(&mut self, keep: bool) -> Option<&mut SymPacked> {
        match self {
            Self::F64 { c, .. } if keep => Some(c),
            _ => None,
        }
    }
}
