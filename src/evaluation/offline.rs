//! The offline features of paper Table III (165 per grasp), for the decision-tree and SVM
//! baselines: per finger, the first three moments, max and min over time of the per-step mean,
//! std and skewness of its taxels (75), and the encoder readings at the times of the finger's
//! maximum and minimum mean pressure (90).

use crate::config::FeatureConfig;
use crate::dataset::Dataset;
use crate::tactile::{
    moments, FeatureError, Observation, FINGER_NAMES, MOMENTS_PER_FINGER, MOMENT_NAMES, N_ENCODERS,
    N_FINGERS,
};

/// Number of Table III features.
pub const OFFLINE_DIM: usize = N_FINGERS * 3 * MOMENTS_PER_FINGER + N_FINGERS * 2 * N_ENCODERS;

/// Table III features of one grasp (its observations, normal or differenced).
///
/// # Panics
/// If the grasp is empty.
pub fn table_iii_features(grasp: &[Observation]) -> Vec<f64> {
    assert!(!grasp.is_empty(), "a grasp has at least one observation");
    let mut out = Vec::with_capacity(OFFLINE_DIM);
    let series = |index: usize| -> Vec<f64> { grasp.iter().map(|o| o[index]).collect() };
    for f in 0..N_FINGERS {
        let base = N_ENCODERS + f * MOMENTS_PER_FINGER;
        for s in 0..3 {
            out.extend(moments(&series(base + s)));
        }
    }
    for f in 0..N_FINGERS {
        let mean = series(N_ENCODERS + f * MOMENTS_PER_FINGER);
        let arg = |better: fn(f64, f64) -> bool| {
            (1..mean.len()).fold(0, |b, t| if better(mean[t], mean[b]) { t } else { b })
        };
        let (tmax, tmin) = (arg(|a, b| a > b), arg(|a, b| a < b));
        out.extend_from_slice(&grasp[tmax][..N_ENCODERS]);
        out.extend_from_slice(&grasp[tmin][..N_ENCODERS]);
    }
    out
}

/// One grasp's Table III features.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureRow {
    /// Class label.
    pub class: String,
    /// Trial number.
    pub trial: u32,
    /// The 165 features.
    pub features: Vec<f64>,
}

/// Table III features of every grasp of a dataset, with the given feature settings (normal or
/// differenced observations).
pub fn feature_rows(
    dataset: &Dataset,
    features: &FeatureConfig,
) -> Result<Vec<FeatureRow>, FeatureError> {
    dataset
        .grasps()
        .iter()
        .map(|g| {
            let mut fx = features.extractor();
            fx.start_grasp();
            let obs = g
                .slices
                .iter()
                .map(|s| fx.observe(s))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(FeatureRow {
                class: g.class.clone(),
                trial: g.trial,
                features: table_iii_features(&obs),
            })
        })
        .collect()
}

/// Names of the Table III features, in order.
pub fn table_iii_names() -> Vec<String> {
    const STATS: [&str; MOMENTS_PER_FINGER] = ["mean", "std", "skewness", "max", "min"];
    let mut names = Vec::with_capacity(OFFLINE_DIM);
    for finger in FINGER_NAMES {
        for series in &MOMENT_NAMES[..3] {
            names.extend(STATS.iter().map(|s| format!("{finger}_{series}_{s}")));
        }
    }
    for finger in FINGER_NAMES {
        for at in ["max", "min"] {
            names.extend((0..N_ENCODERS).map(|e| format!("encoder{e}_at_{finger}_{at}")));
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tactile::OBS_DIM;

    #[test]
    fn features_of_a_hand_built_grasp() {
        // Three steps; the thumb's mean pressure is 1, 5, 3 and encoder 0 is the step index.
        let mut g = [[0.0; OBS_DIM]; 3];
        for (t, m) in [1.0, 5.0, 3.0].into_iter().enumerate() {
            g[t][0] = t as f64;
            g[t][N_ENCODERS] = m;
        }
        let f = table_iii_features(&g);
        assert_eq!(f.len(), OFFLINE_DIM);
        assert_eq!(OFFLINE_DIM, 165);
        assert_eq!(table_iii_names().len(), 165);
        assert_eq!(f[0], 3.0); // mean over time of the thumb's mean pressure
        assert_eq!(f[1], 2.0); // its std (n - 1)
        assert_eq!((f[3], f[4]), (5.0, 1.0));
        let enc = 75;
        assert_eq!(f[enc], 1.0); // encoder 0 at the thumb's max (t = 1)
        assert_eq!(f[enc + N_ENCODERS], 0.0); // and at its min (t = 0)
    }
}
