//! The iCub right hand: its joints and fingertips (the default profile and the layout of the
//! iCub dataset and the shipped bags), and [`IcubSelection`], which picks another profile's
//! joints and patches out of slices in the iCub layout.

use super::{HandProfile, RawSlice, MOMENTS_PER_PATCH};
use thiserror::Error;

/// The iCub right hand's joints 7-15, in the dataset's (and the default profile's) order.
pub const ICUB_JOINTS: [&str; 9] = [
    "r_hand_finger",
    "r_thumb_oppose",
    "r_thumb_proximal",
    "r_thumb_distal",
    "r_index_proximal",
    "r_index_distal",
    "r_middle_proximal",
    "r_middle_distal",
    "r_pinky",
];
/// The iCub fingertips, in the dataset's (and the default profile's) order.
pub const ICUB_FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
/// Taxels per iCub fingertip.
pub const ICUB_TAXELS: usize = 12;
/// Where the 12 taxels of an iCub fingertip sit, in taxel order, in metres: the taxel centres
/// IIT publishes for the iCub FTx2 fingertip (`icub-tech-iit/electronics-boards-public`,
/// `sensor-boards/ftx2`, precise to about 0.5 mm), in its root frame: origin on the rotation
/// axis of the fingertip's support, x along the finger (the tip at x = -20.9 mm), y out of the
/// pad (the pad faces +y), z across the finger. Taxels 0-2 and 5-7 are two rows across the pad,
/// 3 and 4 on its sides, 8-10 where it curves round to the tip, 11 at the tip.
pub const ICUB_TAXEL_POSITIONS: [[f64; 3]; ICUB_TAXELS] = [
    [-0.0103, 0.0022, -0.0038],
    [-0.0103, 0.0044, 0.0],
    [-0.0103, 0.0022, 0.0038],
    [-0.0125, -0.0014, 0.0044],
    [-0.0125, -0.0014, -0.0044],
    [-0.0141, 0.0022, 0.0038],
    [-0.0141, 0.0044, 0.0],
    [-0.0141, 0.0022, -0.0038],
    [-0.0187, 0.0016, -0.0025],
    [-0.0187, 0.00315, 0.0],
    [-0.0187, 0.0016, 0.0025],
    [-0.0209, 0.0, 0.0],
];
/// Values per observation of the iCub right hand: 9 joints + 5 x 5 moments.
pub const ICUB_OBS_DIM: usize = ICUB_JOINTS.len() + ICUB_FINGERS.len() * MOMENTS_PER_PATCH;
/// Name of the default profile.
pub const ICUB_PROFILE: &str = "icub_right_hand";

/// A profile whose joints and patches are all iCub right-hand ones: picks them out of slices
/// in the iCub layout (the dataset, the shipped bags), so a smaller hand can be run on the
/// iCub recordings.
#[derive(Clone, Debug, PartialEq)]
pub struct IcubSelection {
    joints: Vec<usize>,
    fingers: Vec<usize>,
}

/// A profile that cannot be derived from the iCub recordings.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("hand profile {profile} cannot be derived from the iCub recordings: {reason}")]
pub struct NotIcub {
    /// The profile's name.
    pub profile: String,
    /// What does not fit.
    pub reason: String,
}

impl IcubSelection {
    /// The iCub joints and fingertips `profile` names; each patch must be an iCub fingertip
    /// of 12 taxels.
    pub fn new(profile: &HandProfile) -> Result<Self, NotIcub> {
        let not = |reason: String| NotIcub {
            profile: profile.name.clone(),
            reason,
        };
        let joints = profile
            .joints
            .iter()
            .map(|j| {
                ICUB_JOINTS
                    .iter()
                    .position(|n| n == j)
                    .ok_or_else(|| not(format!("joint {j:?} is not one of {ICUB_JOINTS:?}")))
            })
            .collect::<Result<_, _>>()?;
        let fingers = profile
            .patches
            .iter()
            .map(|p| {
                let f = ICUB_FINGERS
                    .iter()
                    .position(|n| *n == p.name)
                    .ok_or_else(|| {
                        not(format!("patch {:?} is not one of {ICUB_FINGERS:?}", p.name))
                    })?;
                match p.taxels {
                    ICUB_TAXELS => Ok(f),
                    n => Err(not(format!(
                        "patch {:?} has {n} taxels, an iCub fingertip {ICUB_TAXELS}",
                        p.name
                    ))),
                }
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { joints, fingers })
    }

    /// Indices of the profile's joints among [`ICUB_JOINTS`].
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }

    /// Indices of the profile's patches among [`ICUB_FINGERS`].
    pub fn fingers(&self) -> &[usize] {
        &self.fingers
    }

    /// The profile's slice of an iCub slice.
    pub fn select(&self, icub: &RawSlice) -> RawSlice {
        RawSlice {
            encoders: self.joints.iter().map(|&j| icub.encoders[j]).collect(),
            taxels: self
                .fingers
                .iter()
                .map(|&f| icub.taxels[f].clone())
                .collect(),
        }
    }
}
