//! The plain baseline a new user would try first: a nearest-class-mean classifier on each grasp's
//! average observation, standardised by the averages seen so far, learning online like STORK-TC.

use crate::classifier::RunningStats;
use crate::tactile::Observation;

/// The mean of the first `k` observations (all of them when `k` exceeds the grasp).
pub fn average_observation(grasp: &[Observation], k: usize) -> Observation {
    let k = k.clamp(1, grasp.len().max(1));
    let mut avg = vec![0.0; grasp.first().map_or(0, Vec::len)];
    for o in &grasp[..k.min(grasp.len())] {
        avg.iter_mut().zip(o).for_each(|(a, v)| *a += v);
    }
    avg.iter_mut().for_each(|a| *a /= k as f64);
    avg
}

/// Nearest class mean in standardised feature space, learned online.
#[derive(Clone, Debug, Default)]
pub struct NearestClassMean {
    scale: Vec<RunningStats>,
    classes: Vec<(String, RunningStats, Observation)>,
}

impl NearestClassMean {
    /// An empty classifier.
    pub fn new() -> Self {
        Self {
            scale: Vec::new(),
            classes: Vec::new(),
        }
    }

    /// The class whose mean is nearest to `x` after standardising every value by the mean and
    /// standard deviation of everything learned so far (`None` before any class is known).
    pub fn predict(&self, x: &[f64]) -> Option<&str> {
        let z = |v: f64, d: usize| {
            let sd = self.scale[d].sd();
            (v - self.scale[d].mean()) / if sd > 0.0 { sd } else { 1.0 }
        };
        self.classes
            .iter()
            .map(|(name, _, mean)| {
                let dist: f64 = (0..x.len().min(mean.len()))
                    .map(|d| (z(x[d], d) - z(mean[d], d)).powi(2))
                    .sum();
                (name, dist)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(name, _)| name.as_str())
    }

    /// Learns one labelled grasp average.
    pub fn learn(&mut self, label: &str, x: &[f64]) {
        self.scale.resize(x.len(), RunningStats::default());
        self.scale.iter_mut().zip(x).for_each(|(s, &v)| s.push(v));
        let i = match self.classes.iter().position(|(n, ..)| n == label) {
            Some(i) => i,
            None => {
                self.classes.push((
                    label.to_string(),
                    RunningStats::default(),
                    vec![0.0; x.len()],
                ));
                self.classes.len() - 1
            }
        };
        let (_, count, mean) = &mut self.classes[i];
        count.push(0.0);
        let n = count.count() as f64;
        mean.iter_mut().zip(x).for_each(|(m, v)| *m += (v - *m) / n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_mean_after_standardising() {
        let mut ncm = NearestClassMean::new();
        assert_eq!(ncm.predict(&[0.0; 34]), None);
        let mut a = vec![0.0; 34];
        let mut b = vec![0.0; 34];
        // Value 0 separates the classes by 1 unit, value 1 by 1000 units of noise-free offset;
        // both matter once standardised.
        a[0] = 0.0;
        b[0] = 1.0;
        a[1] = 0.0;
        b[1] = 1000.0;
        ncm.learn("a", &a);
        ncm.learn("b", &b);
        let mut x = vec![0.0; 34];
        x[0] = 0.9;
        x[1] = 100.0;
        assert_eq!(ncm.predict(&x), Some("a")); // 0.9 near b, but 100 of 1000 is nearer a
        x[1] = 900.0;
        assert_eq!(ncm.predict(&x), Some("b"));
        let g = [a, b];
        assert_eq!(average_observation(&g, 2)[1], 500.0);
        assert_eq!(average_observation(&g, 1)[1], 0.0);
    }
}
