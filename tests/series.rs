//! The series generators against the shipped benchmark inputs (`data/reference/otl`):
//! Henon and Lorenz bit for bit; Mackey-Glass and the noise columns (numpy's generator in the
//! originals, ours here) by their statistics and dynamics.

mod common;

use stork::regression::series::{self, sample_sd};

fn column(name: &str, c: usize) -> Vec<f64> {
    let t = common::reference_table(name);
    (0..t.rows()).map(|r| t.row(r)[c]).collect()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample autocorrelation at `lag`.
fn autocorrelation(x: &[f64], lag: usize) -> f64 {
    let m = mean(x);
    let var: f64 = x.iter().map(|v| (v - m).powi(2)).sum();
    let cov: f64 = x
        .iter()
        .zip(&x[lag..])
        .map(|(a, b)| (a - m) * (b - m))
        .sum();
    cov / var
}

#[test]
fn henon_and_lorenz_regenerate_the_shipped_files_exactly() {
    let henon = column("input_henon.csv", 0);
    assert_eq!(henon.len(), 6001);
    assert_eq!(series::henon(6001), henon);
    assert_eq!(series::henon(6001), column("input_henon_ir.csv", 0));
    let lorenz = column("input_lorenz.csv", 0);
    assert_eq!(series::lorenz(6001), lorenz);
    assert_eq!(series::lorenz(6001), column("input_lorenz_ir.csv", 0));
    let xyz = series::lorenz_xyz(6001);
    for c in 0..3 {
        let want = column("input_lorenz_xyz.csv", c);
        assert!(xyz.iter().zip(&want).all(|(s, w)| s[c] == *w), "column {c}");
    }
    // A shorter run is a prefix of a longer one.
    assert_eq!(series::henon(10), henon[..10]);
}

#[test]
fn mackey_glass_has_the_statistics_and_dynamics_of_the_shipped_series() {
    let shipped = column("input_mackeyglass.csv", 0);
    assert_eq!(shipped, column("input_mackeyglass_ir.csv", 0));
    for seed in [42, 7] {
        let ours = series::mackey_glass(6001, seed);
        assert_eq!(ours.len(), 6001);
        assert!((mean(&ours) - mean(&shipped)).abs() < 0.01, "seed {seed}");
        let (sa, sb) = (sample_sd(&ours), sample_sd(&shipped));
        assert!((sa - sb).abs() < 0.03 * sb, "seed {seed}: sd {sa} vs {sb}");
        let (mina, minb) = (
            ours.iter().cloned().fold(1.0, f64::min),
            shipped.iter().cloned().fold(1.0, f64::min),
        );
        assert!(
            (mina - minb).abs() < 0.02,
            "seed {seed}: min {mina} vs {minb}"
        );
        for lag in [1, 5, 17, 50] {
            let (ra, rb) = (autocorrelation(&ours, lag), autocorrelation(&shipped, lag));
            assert!(
                (ra - rb).abs() < 0.05,
                "seed {seed}, lag {lag}: {ra} vs {rb}"
            );
        }
    }
    // The seed only sets the initial history: different seeds, different series.
    assert_ne!(series::mackey_glass(100, 1), series::mackey_glass(100, 2));
}

#[test]
fn noise_columns_are_white_with_the_series_spread() {
    for (file, clean) in [
        ("input_mackeyglass_ir.csv", "input_mackeyglass.csv"),
        ("input_henon_ir.csv", "input_henon.csv"),
        ("input_lorenz_ir.csv", "input_lorenz.csv"),
    ] {
        let x = column(clean, 0);
        let sd = sample_sd(&x);
        let generated = series::with_noise_column(&x, 1000);
        let ours: Vec<f64> = (0..generated.rows()).map(|r| generated.row(r)[1]).collect();
        for (name, noise) in [("shipped", column(file, 1)), ("generated", ours)] {
            let s = sample_sd(&noise);
            assert!((s - sd).abs() < 0.04 * sd, "{file} {name}: sd {s} vs {sd}");
            assert!(mean(&noise).abs() < 0.05 * sd, "{file} {name}");
            for lag in [1, 2, 17] {
                let r = autocorrelation(&noise, lag);
                assert!(r.abs() < 0.05, "{file} {name}, lag {lag}: {r}");
            }
        }
    }
}
