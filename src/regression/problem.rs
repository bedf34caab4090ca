//! The six problems of Table I: their series, dimensions and windows, and the paper's figures.

use super::models::ModelKind;
use super::series;
use crate::table::Table;
use serde::{Deserialize, Serialize};

/// One benchmark problem of Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Problem {
    /// Mackey-Glass (tau = 17), x(t) only.
    MackeyGlass,
    /// Henon map, x only.
    Henon,
    /// Lorenz system, x / 100 only.
    Lorenz,
    /// Mackey-Glass with an irrelevant white-noise input.
    MackeyGlassIr,
    /// Henon with an irrelevant white-noise input.
    HenonIr,
    /// Lorenz with an irrelevant white-noise input.
    LorenzIr,
}

impl Problem {
    /// Every problem, in the order of Table I.
    pub const ALL: [Problem; 6] = [
        Self::MackeyGlass,
        Self::Henon,
        Self::Lorenz,
        Self::MackeyGlassIr,
        Self::HenonIr,
        Self::LorenzIr,
    ];

    /// The key used in JSON output.
    pub fn key(self) -> &'static str {
        match self {
            Self::MackeyGlass => "mackey_glass",
            Self::Henon => "henon",
            Self::Lorenz => "lorenz",
            Self::MackeyGlassIr => "mackey_glass_ir",
            Self::HenonIr => "henon_ir",
            Self::LorenzIr => "lorenz_ir",
        }
    }

    /// A display name.
    pub fn label(self) -> &'static str {
        match self {
            Self::MackeyGlass => "Mackey-Glass",
            Self::Henon => "Henon",
            Self::Lorenz => "Lorenz",
            Self::MackeyGlassIr => "Mackey-Glass IR",
            Self::HenonIr => "Henon IR",
            Self::LorenzIr => "Lorenz IR",
        }
    }

    /// The shipped input file in `data/reference/otl` (6001 rows).
    pub fn file_name(self) -> &'static str {
        match self {
            Self::MackeyGlass => "input_mackeyglass.csv",
            Self::Henon => "input_henon.csv",
            Self::Lorenz => "input_lorenz.csv",
            Self::MackeyGlassIr => "input_mackeyglass_ir.csv",
            Self::HenonIr => "input_henon_ir.csv",
            Self::LorenzIr => "input_lorenz_ir.csv",
        }
    }

    /// Whether the problem has the extra white-noise input.
    pub fn is_ir(self) -> bool {
        matches!(self, Self::MackeyGlassIr | Self::HenonIr | Self::LorenzIr)
    }

    /// The problem without the noise input.
    pub fn clean(self) -> Problem {
        match self {
            Self::MackeyGlassIr => Self::MackeyGlass,
            Self::HenonIr => Self::Henon,
            Self::LorenzIr => Self::Lorenz,
            p => p,
        }
    }

    /// Input dimension D (1, or 2 with the noise column).
    pub fn input_dim(self) -> usize {
        if self.is_ir() {
            2
        } else {
            1
        }
    }

    /// Window length: 25 for Mackey-Glass, 5 otherwise (the paper).
    pub fn tau(self) -> usize {
        if self.clean() == Self::MackeyGlass {
            25
        } else {
            5
        }
    }

    /// A fresh series of `rows` rows (see [`series`]); `seed` drives the Mackey-Glass history
    /// and the noise column (Henon and Lorenz are deterministic).
    pub fn generate(self, rows: usize, seed: u64) -> Table {
        let x = match self.clean() {
            Self::MackeyGlass => series::mackey_glass(rows, seed),
            Self::Henon => series::henon(rows),
            _ => series::lorenz(rows),
        };
        if self.is_ir() {
            series::with_noise_column(&x, seed.wrapping_add(1000))
        } else {
            series::one_column(&x)
        }
    }

    /// The paper's Table I (MNAE, RMSE) for a model, where it has one.
    pub fn paper(self, model: ModelKind) -> Option<(f64, f64)> {
        use ModelKind::*;
        let row: [(f64, f64); 4] = match self {
            Self::MackeyGlass => [
                (0.1232, 0.0314),
                (0.0053, 0.0015),
                (0.0024, 0.0007),
                (0.0006, 0.0002),
            ],
            Self::Henon => [
                (0.2200, 0.1958),
                (0.0141, 0.0130),
                (0.0033, 0.0039),
                (0.0004, 0.0005),
            ],
            Self::Lorenz => [
                (0.0005, 0.0001),
                (0.5033, 0.0661),
                (0.0365, 0.0081),
                (0.0003, 0.0002),
            ],
            Self::MackeyGlassIr => [
                (0.1235, 0.0315),
                (0.7882, 0.2023),
                (0.8071, 0.2080),
                (0.0006, 0.0002),
            ],
            Self::HenonIr => [
                (0.2380, 0.2508),
                (0.8123, 0.7006),
                (0.7837, 0.6816),
                (0.0004, 0.0005),
            ],
            Self::LorenzIr => [
                (0.0182, 0.0050),
                (0.8717, 0.1153),
                (0.9016, 0.1190),
                (0.0003, 0.0002),
            ],
        };
        match model {
            Sogp => Some(row[0]),
            RlsEsn => Some(row[1]),
            Oesgp => Some(row[2]),
            StorkGp => Some(row[3]),
            SogpWindow => None,
        }
    }
}
