//! The offline features of paper Table III (165 per grasp of the iCub hand), for the
//! decision-tree and SVM baselines: per patch, the first three moments, max and min over time of
//! the per-step mean, std and skewness of its taxels (75), and the joint readings at the times of
//! the patch's maximum and minimum mean pressure (90).

use crate::dataset::Dataset;
use crate::tactile::FeatureSettings;
use crate::tactile::{moments, FeatureError, HandProfile, Observation, MOMENTS_PER_PATCH};

/// Number of Table III features of a hand of `joints` joints and `patches` patches (165 for the
/// iCub's 9 and 5).
pub fn offline_dim(joints: usize, patches: usize) -> usize {
    patches * 3 * MOMENTS_PER_PATCH + patches * 2 * joints
}

/// Table III features of one grasp (its observations, normal or differenced) of a hand of
/// `joints` joints and `patches` patches.
///
/// # Panics
/// If the grasp is empty.
pub fn table_iii_features(grasp: &[Observation], joints: usize, patches: usize) -> Vec<f64> {
    assert!(!grasp.is_empty(), "a grasp has at least one observation");
    let mut out = Vec::with_capacity(offline_dim(joints, patches));
    let series = |index: usize| -> Vec<f64> { grasp.iter().map(|o| o[index]).collect() };
    for f in 0..patches {
        let base = joints + f * MOMENTS_PER_PATCH;
        for s in 0..3 {
            out.extend(moments(&series(base + s)));
        }
    }
    for f in 0..patches {
        let mean = series(joints + f * MOMENTS_PER_PATCH);
        let arg = |better: fn(f64, f64) -> bool| {
            (1..mean.len()).fold(0, |b, t| if better(mean[t], mean[b]) { t } else { b })
        };
        let (tmax, tmin) = (arg(|a, b| a > b), arg(|a, b| a < b));
        out.extend_from_slice(&grasp[tmax][..joints]);
        out.extend_from_slice(&grasp[tmin][..joints]);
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

/// Table III features of every grasp of a dataset (in the layout of the settings' hand), with
/// the given feature settings (normal or differenced observations).
pub fn feature_rows(
    dataset: &Dataset,
    features: &FeatureSettings,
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
                features: table_iii_features(
                    &obs,
                    features.hand().joints().len(),
                    features.hand().patches().len(),
                ),
            })
        })
        .collect()
}

/// Names of the Table III features of `hand`, in order.
pub fn table_iii_names(hand: &HandProfile) -> Vec<String> {
    use crate::tactile::MOMENT_NAMES;
    let (joints, patches) = (hand.joints().len(), hand.patches().len());
    let mut names = Vec::with_capacity(offline_dim(joints, patches));
    for p in hand.patches() {
        for series in &MOMENT_NAMES[..3] {
            names.extend(
                MOMENT_NAMES
                    .iter()
                    .map(|s| format!("{}_{series}_{s}", p.name)),
            );
        }
    }
    for p in hand.patches() {
        for at in ["max", "min"] {
            names.extend((0..joints).map(|e| format!("encoder{e}_at_{}_{at}", p.name)));
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tactile::{HandProfile, TaxelConvention};

    #[test]
    fn features_of_a_hand_built_grasp() {
        // Three steps; the thumb's mean pressure is 1, 5, 3 and encoder 0 is the step index.
        let mut g = vec![vec![0.0; 34]; 3];
        for (t, m) in [1.0, 5.0, 3.0].into_iter().enumerate() {
            g[t][0] = t as f64;
            g[t][9] = m;
        }
        let f = table_iii_features(&g, 9, 5);
        assert_eq!(f.len(), offline_dim(9, 5));
        assert_eq!(offline_dim(9, 5), 165);
        let icub = HandProfile::icub(TaxelConvention::DATASET);
        assert_eq!(table_iii_names(&icub).len(), 165);
        assert_eq!(f[0], 3.0); // mean over time of the thumb's mean pressure
        assert_eq!(f[1], 2.0); // its std (n - 1)
        assert_eq!((f[3], f[4]), (5.0, 1.0));
        let enc = 75;
        assert_eq!(f[enc], 1.0); // encoder 0 at the thumb's max (t = 1)
        assert_eq!(f[enc + 9], 0.0); // and at its min (t = 0)
    }
}
