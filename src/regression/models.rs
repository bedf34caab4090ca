//! The models of the regression benchmarks behind the protocol's one interface,
//! [`OnlineModel`], and their run on a table by that protocol.

use super::esn::{Reservoir, ReservoirParams, RlsEsn, RlsParams};
use super::BenchError;
use crate::gp::{SparseOnlineGp, StorkGp, StorkParams, Window};
use crate::protocol::{check_table, run_with_progress, OnlineModel, Trained};
use crate::table::Table;
use serde::{Deserialize, Serialize};

/// RLS-ESN with its dimensions, for the protocol.
struct Esn {
    model: RlsEsn,
    dims: (usize, usize),
}

impl OnlineModel for Esn {
    fn dims(&self) -> (usize, usize) {
        self.dims
    }
    fn push_predict(&mut self, u: &[f64], mean: &mut [f64]) -> f64 {
        self.model.push_predict(u, mean);
        f64::NAN
    }
    fn train(&mut self, y: &[f64]) -> Trained {
        self.model.train(y);
        Trained {
            n_basis: 0,
            deleted: None,
        }
    }
}

/// A sparse online GP whose input is produced by a feature map of the input stream (a
/// stacked window, a reservoir), with the plain SE kernel on that feature vector.
#[derive(Debug, Clone)]
pub struct FeatureSogp<F> {
    features: F,
    gp: SparseOnlineGp,
    dims: (usize, usize),
}

/// A map from the input stream to the feature vector a [`FeatureSogp`] regresses on.
pub trait FeatureMap {
    /// Advances with input `u`.
    fn push(&mut self, u: &[f64]);
    /// The current feature vector.
    fn features(&self) -> &[f64];
}

impl FeatureMap for Window {
    fn push(&mut self, u: &[f64]) {
        Window::push(self, u);
    }
    fn features(&self) -> &[f64] {
        self.state()
    }
}

impl FeatureMap for Reservoir {
    fn push(&mut self, u: &[f64]) {
        Reservoir::push(self, u);
    }
    fn features(&self) -> &[f64] {
        self.state()
    }
}

impl<F: FeatureMap> OnlineModel for FeatureSogp<F> {
    fn dims(&self) -> (usize, usize) {
        self.dims
    }
    fn push_predict(&mut self, u: &[f64], mean: &mut [f64]) -> f64 {
        self.features.push(u);
        self.gp.predict(self.features.features(), mean)
    }
    fn train(&mut self, y: &[f64]) -> Trained {
        let outcome = self.gp.train(self.features.features(), y);
        Trained::after(outcome, self.gp.n_basis())
    }
}

/// Which model of Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// STORK-GP: window + recursive ARD kernel + SOGP.
    StorkGp,
    /// SOGP, SE kernel on x(t) only (memoryless; the paper's SOGP column).
    Sogp,
    /// SOGP, SE kernel on the stacked window `[x(t), ..., x(t - tau + 1)]`.
    SogpWindow,
    /// Echo-state network with a recursive-least-squares readout.
    RlsEsn,
    /// Online echo-state GP: the same reservoir feeding a SOGP.
    Oesgp,
}

impl ModelKind {
    /// Every model, in the order of the table.
    pub const ALL: [ModelKind; 5] = [
        Self::Sogp,
        Self::SogpWindow,
        Self::RlsEsn,
        Self::Oesgp,
        Self::StorkGp,
    ];

    /// The key used in JSON output.
    pub fn key(self) -> &'static str {
        match self {
            Self::StorkGp => "stork_gp",
            Self::Sogp => "sogp",
            Self::SogpWindow => "sogp_window",
            Self::RlsEsn => "rls_esn",
            Self::Oesgp => "oesgp",
        }
    }

    /// A display name.
    pub fn label(self) -> &'static str {
        match self {
            Self::StorkGp => "STORK-GP",
            Self::Sogp => "SOGP",
            Self::SogpWindow => "SOGP window",
            Self::RlsEsn => "RLS-ESN",
            Self::Oesgp => "OESGP",
        }
    }
}

/// A fully specified benchmark model: what to build and with which hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ModelSpec {
    /// STORK-GP with these parameters (tau = 1 is the memoryless SE SOGP).
    Stork(StorkParams),
    /// SE SOGP on a stacked window of `tau` slots of `input_dim` values; `gp` has tau = 1 and
    /// input dimension `tau * input_dim`.
    StackedSe {
        /// Window length.
        tau: usize,
        /// Dimension of one input.
        input_dim: usize,
        /// The SOGP on the stacked vector.
        gp: StorkParams,
    },
    /// RLS-ESN.
    RlsEsn {
        /// The reservoir.
        reservoir: ReservoirParams,
        /// The readout.
        rls: RlsParams,
        /// Dimension of one input.
        input_dim: usize,
        /// Number of outputs.
        output_dim: usize,
    },
    /// OESGP: a reservoir feeding an SE SOGP (`gp` has tau = 1, input dimension = neurons).
    Oesgp {
        /// The reservoir.
        reservoir: ReservoirParams,
        /// Dimension of one input.
        input_dim: usize,
        /// The SOGP on the reservoir state.
        gp: StorkParams,
    },
}

impl ModelSpec {
    /// Dimension D of one input.
    pub fn input_dim(&self) -> usize {
        match self {
            Self::Stork(p) => p.input_dim,
            Self::StackedSe { input_dim, .. }
            | Self::RlsEsn { input_dim, .. }
            | Self::Oesgp { input_dim, .. } => *input_dim,
        }
    }

    /// Number of outputs P.
    pub fn output_dim(&self) -> usize {
        match self {
            Self::Stork(p) | Self::StackedSe { gp: p, .. } | Self::Oesgp { gp: p, .. } => {
                p.output_dim
            }
            Self::RlsEsn { output_dim, .. } => *output_dim,
        }
    }

    /// The GP parameters, for the GP-based models.
    pub fn gp_params(&self) -> Option<&StorkParams> {
        match self {
            Self::Stork(p) | Self::StackedSe { gp: p, .. } | Self::Oesgp { gp: p, .. } => Some(p),
            Self::RlsEsn { .. } => None,
        }
    }

    /// Builds the model.
    pub fn build(&self) -> Result<Box<dyn OnlineModel>, BenchError> {
        let dims = (self.input_dim(), self.output_dim());
        Ok(match self {
            Self::Stork(p) => Box::new(StorkGp::new(p.validate()?)),
            Self::StackedSe { tau, input_dim, gp } => Box::new(FeatureSogp {
                features: Window::new(*tau, *input_dim),
                gp: SparseOnlineGp::new(&gp.validate()?),
                dims,
            }),
            Self::RlsEsn {
                reservoir,
                rls,
                input_dim,
                output_dim,
            } => Box::new(Esn {
                model: RlsEsn::new(reservoir, rls, *input_dim, *output_dim)?,
                dims,
            }),
            Self::Oesgp {
                reservoir,
                input_dim,
                gp,
            } => Box::new(FeatureSogp {
                features: Reservoir::new(reservoir, *input_dim)?,
                gp: SparseOnlineGp::new(&gp.validate()?),
                dims,
            }),
        })
    }

    /// The feature vectors the GP of this model sees over the first `steps` steps of the
    /// protocol (window states, stacked windows or reservoir states); `None` for RLS-ESN.
    pub fn gp_inputs(
        &self,
        table: &Table,
        steps: usize,
    ) -> Result<Option<Vec<Vec<f64>>>, BenchError> {
        check_table(table, self.input_dim(), self.output_dim(), steps)?;
        let d = self.input_dim();
        let collect = |f: &mut dyn FeatureMap| {
            (0..steps)
                .map(|t| {
                    f.push(&table.row(t)[..d]);
                    f.features().to_vec()
                })
                .collect()
        };
        Ok(match self {
            Self::Stork(p) => Some(collect(&mut Window::new(p.tau, d))),
            Self::StackedSe { tau, .. } => Some(collect(&mut Window::new(*tau, d))),
            Self::Oesgp { reservoir, .. } => Some(collect(&mut Reservoir::new(reservoir, d)?)),
            Self::RlsEsn { .. } => None,
        })
    }
}

/// Runs the protocol ([`crate::protocol`]) on `spec`'s model for `steps` steps. Returns the
/// predictions, `steps x P` row-major; `on_step(t)` is called after each step.
pub fn run_online(
    spec: &ModelSpec,
    table: &Table,
    steps: usize,
    on_step: impl FnMut(usize),
) -> Result<Vec<f64>, BenchError> {
    let mut model = spec.build()?;
    Ok(run_with_progress(model.as_mut(), table, Some(steps), on_step)?.means)
}
