//! Generators of the benchmark series (`reference/otl/README.md`): Henon, Lorenz, Mackey-Glass,
//! and the white-noise column of the "IR" (irrelevant input) variants.
//!
//! Henon and Lorenz are deterministic and reproduce the shipped files bit for bit. Mackey-Glass
//! and the noise columns draw from [`SplitMix64`], not from numpy's generator, so a generated
//! series has the dynamics and statistics of the shipped one, not its values.

use crate::rng::SplitMix64;
use crate::table::Table;

/// Henon iterates dropped before the first sample.
pub const HENON_DISCARD: usize = 1000;
/// Lorenz RK4 steps dropped before the first sample (30 time units at dt = 0.01).
pub const LORENZ_DISCARD: usize = 3000;
/// Lorenz integration step.
pub const LORENZ_DT: f64 = 0.01;
/// Mackey-Glass samples dropped before the first kept one.
pub const MACKEY_GLASS_DISCARD: usize = 1000;
/// Mackey-Glass delay (time units).
pub const MACKEY_GLASS_DELAY: usize = 17;
/// Mackey-Glass Euler sub-steps per sample (step 0.1).
pub const MACKEY_GLASS_SUBSTEPS: usize = 10;
/// Seeds of the noise columns of the shipped IR series (numpy `RandomState`; our generator
/// takes the same numbers as its seeds).
pub const NOISE_SEEDS: [u64; 3] = [1000, 1001, 1002];

/// One Henon step: `x' = 1 - 1.4 x^2 + y`, `y' = 0.3 x`.
pub fn henon_step(x: f64, y: f64) -> (f64, f64) {
    (1.0 - 1.4 * x * x + y, 0.3 * x)
}

/// `n` samples of the Henon map's x from (0, 0), the first [`HENON_DISCARD`] iterates dropped.
pub fn henon(n: usize) -> Vec<f64> {
    let (mut x, mut y) = (0.0, 0.0);
    let mut out = Vec::with_capacity(n);
    for i in 0..HENON_DISCARD + n {
        (x, y) = henon_step(x, y);
        if i >= HENON_DISCARD {
            out.push(x);
        }
    }
    out
}

/// The Lorenz vector field with sigma 10, rho 28, beta 8/3.
pub fn lorenz_field(s: [f64; 3]) -> [f64; 3] {
    let [x, y, z] = s;
    [10.0 * (y - x), x * (28.0 - z) - y, x * y - 8.0 / 3.0 * z]
}

/// One classic RK4 step: `s + dt/6 (k1 + 2 k2 + 2 k3 + k4)`.
pub fn rk4_step(s: [f64; 3], dt: f64) -> [f64; 3] {
    let at = |base: [f64; 3], k: [f64; 3], h: f64| std::array::from_fn(|i| base[i] + h * k[i]);
    let k1 = lorenz_field(s);
    let k2 = lorenz_field(at(s, k1, dt / 2.0));
    let k3 = lorenz_field(at(s, k2, dt / 2.0));
    let k4 = lorenz_field(at(s, k3, dt));
    std::array::from_fn(|i| s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// `n` samples of the Lorenz state (x, y, z) / 100 from (1, 1, 1), one per RK4 step of
/// [`LORENZ_DT`], the first [`LORENZ_DISCARD`] steps dropped.
pub fn lorenz_xyz(n: usize) -> Vec<[f64; 3]> {
    let mut s = [1.0; 3];
    for _ in 0..LORENZ_DISCARD {
        s = rk4_step(s, LORENZ_DT);
    }
    (0..n)
        .map(|_| {
            s = rk4_step(s, LORENZ_DT);
            s.map(|v| v * 0.01)
        })
        .collect()
}

/// The x component of [`lorenz_xyz`].
pub fn lorenz(n: usize) -> Vec<f64> {
    lorenz_xyz(n).into_iter().map(|s| s[0]).collect()
}

/// The Mackey-Glass right-hand side `0.2 x_d / (1 + x_d^10) - 0.1 x` for delayed value `x_d`.
pub fn mackey_glass_rate(x: f64, delayed: f64) -> f64 {
    0.2 * delayed / (1.0 + delayed.powi(10)) - 0.1 * x
}

/// `n` samples of the Mackey-Glass series: Euler with step 0.1, one sample per time unit, the
/// delayed history initialised to `1.2 + U(-0.1, 0.1)` from `seed`, current value 1.2,
/// [`MACKEY_GLASS_DISCARD`] samples dropped, then `y = tanh(x - 1)`.
pub fn mackey_glass(n: usize, seed: u64) -> Vec<f64> {
    let lag = MACKEY_GLASS_DELAY * MACKEY_GLASS_SUBSTEPS;
    let h = 1.0 / MACKEY_GLASS_SUBSTEPS as f64;
    let mut rng = SplitMix64::new(seed);
    // Ring buffer of the last `lag` values, oldest at `head`.
    let mut history: Vec<f64> = (0..lag).map(|_| 1.2 + rng.uniform_in(-0.1, 0.1)).collect();
    let mut head = 0;
    let mut x = 1.2;
    let mut out = Vec::with_capacity(n);
    for i in 0..MACKEY_GLASS_DISCARD + n {
        for _ in 0..MACKEY_GLASS_SUBSTEPS {
            let delayed = history[head];
            history[head] = x;
            head = (head + 1) % lag;
            x += h * mackey_glass_rate(x, delayed);
        }
        if i >= MACKEY_GLASS_DISCARD {
            out.push((x - 1.0).tanh());
        }
    }
    out
}

/// Sample standard deviation (N - 1); 0 below two values.
pub fn sample_sd(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
}

/// `n` values of Gaussian white noise with standard deviation `sd`.
pub fn white_noise(n: usize, sd: f64, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64::new(seed);
    (0..n).map(|_| sd * rng.normal()).collect()
}

/// A one-column table of `x`.
pub fn one_column(x: &[f64]) -> Table {
    let rows: Vec<Vec<f64>> = x.iter().map(|&v| vec![v]).collect();
    Table::from_rows(&rows)
}

/// The IR variant of `x`: columns `x, noise`, the noise white with the standard deviation of `x`.
pub fn with_noise_column(x: &[f64], seed: u64) -> Table {
    let noise = white_noise(x.len(), sample_sd(x), seed);
    let rows: Vec<Vec<f64>> = x.iter().zip(&noise).map(|(&a, &b)| vec![a, b]).collect();
    Table::from_rows(&rows)
}
