//! The latest sensor values the pipeline accepted, for whoever shows the hand (the labelling
//! station): checked, in the hand profile's order, each patch's taxels as pressures under the
//! patch's convention. Observers read them here instead of reading the raw messages again.

use crate::tactile::HandProfile;

/// The latest accepted joint values and pressures, and how many sensor messages were accepted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sensors {
    joints: Vec<f64>,
    pressures: Vec<Vec<f64>>,
    messages: u64,
}

impl Sensors {
    /// The profile's joint values of the latest accepted joint state (empty before one).
    pub fn joints(&self) -> &[f64] {
        &self.joints
    }

    /// Each profile patch's pressures in the latest accepted tactile message (empty before one).
    pub fn pressures(&self) -> &[Vec<f64>] {
        &self.pressures
    }

    /// Sensor messages (joint and tactile states) accepted so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// A joint state's checked values, accepted.
    pub(super) fn joints_accepted(&mut self, values: &[f64]) {
        self.joints.clear();
        self.joints.extend_from_slice(values);
        self.messages += 1;
    }

    /// A tactile message's checked raw taxels (one list per patch of `hand`), accepted.
    pub(super) fn taxels_accepted(&mut self, hand: &HandProfile, taxels: &[Vec<f64>]) {
        self.pressures.resize_with(taxels.len(), Vec::new);
        for ((out, raw), patch) in self.pressures.iter_mut().zip(taxels).zip(hand.patches()) {
            out.clear();
            out.extend(raw.iter().map(|&r| patch.convention.pressure(r)));
        }
        self.messages += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tactile::TaxelConvention;

    #[test]
    fn pressures_follow_each_patch_convention_and_values_are_replaced() {
        let hand = HandProfile::icub(TaxelConvention::Inverted { full_scale: 255.0 });
        let mut s = Sensors::default();
        s.joints_accepted(&[1.0, 2.0]);
        s.joints_accepted(&[3.0]);
        assert_eq!(s.joints(), &[3.0]);
        let taxels: Vec<Vec<f64>> = (0..5).map(|k| vec![250.0 - k as f64; 12]).collect();
        s.taxels_accepted(&hand, &taxels);
        assert_eq!(s.pressures().len(), 5);
        assert_eq!(s.pressures()[0], vec![5.0; 12]);
        assert_eq!(s.pressures()[4], vec![9.0; 12]);
        assert_eq!(s.messages(), 3);
    }
}
