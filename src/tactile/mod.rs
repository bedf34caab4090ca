//! Observations from the hand (docs/algorithm.md §1): the joints and tactile patches a
//! [`HandProfile`] names, reduced to one observation per time step: the joint values in the
//! profile's order, then five moments of each patch's pressures.
//!
//! Per patch the pressures give five moments: mean, standard deviation (n - 1), skewness
//! (population), max and min. Each patch's raw-taxel convention, an optional fixed-range
//! normalisation and the differenced mode (o_t - o_first) are options of
//! [`FeatureExtractor`]. The iCub right hand (9 joints, 5 fingertips of 12 taxels: 34 values)
//! is the default profile and the layout of the iCub dataset; [`IcubSelection`] derives the
//! slices of another profile from it.

mod features;
mod hand;
mod icub;

pub use features::{moments, FeatureError, FeatureExtractor, FeatureSettings, Normalisation};
pub use hand::{HandLayout, HandProfile, Patch, ProfileError, TaxelConvention};
pub use icub::{
    IcubSelection, NotIcub, ICUB_FINGERS, ICUB_JOINTS, ICUB_OBS_DIM, ICUB_PROFILE, ICUB_TAXELS,
    ICUB_TAXEL_POSITIONS,
};

/// Moments per patch: mean, std, skewness, max, min.
pub const MOMENTS_PER_PATCH: usize = 5;
/// Names of the five moments, in observation order.
pub const MOMENT_NAMES: [&str; MOMENTS_PER_PATCH] = ["mean", "std", "skewness", "max", "min"];

/// One observation of the hand: the profile's joint values, then 5 moments per patch.
pub type Observation = Vec<f64>;

/// One time slice as the hand reports it, in the profile's order.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSlice {
    /// Joint values, one per profile joint (degrees on the iCub).
    pub encoders: Vec<f64>,
    /// Raw taxel readings, one list per patch with the patch's taxel count.
    pub taxels: Vec<Vec<f64>>,
}

#[cfg(test)]
mod tests;
