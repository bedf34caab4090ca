//! A small seeded pseudo-random generator (SplitMix64) for reproducible shuffles, sensor
//! perturbations, benchmark series and reservoirs: the same seed gives the same stream on every
//! platform and release. It is not numpy's generator, so series it makes have the statistics of
//! the shipped ones, not their bits.

/// SplitMix64 (Steele, Lea, Flood 2014): 64-bit state, one multiply-xorshift output per step.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
    /// The second normal deviate of the last Box-Muller pair of [`normal`](Self::normal).
    spare: Option<f64>,
}

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n) (n > 0), by rejection so every value is equally likely.
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "below(0)");
        let n = n as u64;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let v = self.next_u64();
            if v < zone {
                return (v % n) as usize;
            }
        }
    }

    /// Standard normal deviate (Box-Muller, both values of a pair used in turn).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (r, theta) = self.box_muller();
        self.spare = Some(r * theta.sin());
        r * theta.cos()
    }

    /// Standard normal deviate from a fresh Box-Muller pair each call (one value used): the
    /// stream the sensor perturbations of `stork evaluate` and `stork bench soak` draw from.
    pub fn normal_unpaired(&mut self) -> f64 {
        let (r, theta) = self.box_muller();
        r * theta.cos()
    }

    /// Radius and angle of a Box-Muller pair (1 - u lies in (0, 1], so the log is finite).
    fn box_muller(&mut self) -> (f64, f64) {
        let r = (-2.0 * (1.0 - self.uniform()).ln()).sqrt();
        (r, std::f64::consts::TAU * self.uniform())
    }

    /// Fisher-Yates shuffle in place.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            items.swap(i, self.below(i + 1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_first_output_and_ranges() {
        // SplitMix64 from seed 0 starts 0xE220A8397B1DCDAF (the published test vector).
        assert_eq!(SplitMix64::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
        let mut r = SplitMix64::new(7);
        let mut counts = [0usize; 3];
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..30_000 {
            counts[r.below(3)] += 1;
            let z = r.normal_unpaired();
            sum += z;
            sq += z * z;
        }
        assert!(
            counts.iter().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
        assert!((sum / 30_000.0).abs() < 0.03 && (sq / 30_000.0 - 1.0).abs() < 0.05);
        let mut v: Vec<u32> = (0..10).collect();
        r.shuffle(&mut v);
        // The paired normal: moments, and its first value equals the unpaired one.
        let (mut a, mut b) = (SplitMix64::new(9), SplitMix64::new(9));
        assert_eq!(a.normal(), b.normal_unpaired());
        let z: Vec<f64> = (0..100_000).map(|_| a.normal()).collect();
        let m = z.iter().sum::<f64>() / z.len() as f64;
        let var = z.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (z.len() - 1) as f64;
        assert!(m.abs() < 0.01 && (var - 1.0).abs() < 0.02, "{m} {var}");
        let u = a.uniform_in(-2.0, 3.0);
        assert!((-2.0..3.0).contains(&u));
        let mut sorted = v.clone();
        sorted.sort();
        assert_eq!(sorted, (0..10).collect::<Vec<_>>());
        assert_ne!(v, sorted, "the shuffle moved nothing");
    }

    #[test]
    fn shuffles_draw_every_permutation_equally_often() {
        let mut r = SplitMix64::new(3);
        let mut counts = std::collections::BTreeMap::new();
        for _ in 0..60_000 {
            let mut v = [0u8, 1, 2];
            r.shuffle(&mut v);
            *counts.entry(v).or_insert(0usize) += 1;
        }
        assert_eq!(counts.len(), 6, "{counts:?}");
        assert!(
            counts.values().all(|&c| (9_500..10_500).contains(&c)),
            "{counts:?}"
        );
    }
}
