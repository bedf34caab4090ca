//! Where the page draws each patch's taxels: the hand profile's positions seen along the axis
//! they spread least on.

use serde::Serialize;

/// How the page lays out one patch's taxels, fixed for a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PatchLayout {
    /// Patch name.
    pub name: String,
    /// Where each taxel is drawn, `[across, down]`, the taxel positions of the profile seen along
    /// the axis they spread least on, scaled so that the wider side spans 0 to 1 (`None`: the
    /// profile gives no positions, the page draws a grid).
    pub positions: Option<Vec<[f64; 2]>>,
}

/// Positions in 3-D seen along the axis they spread least on (the last such axis on a tie):
/// the other two axes in order, the first across and the second up, as `[across, down]`
/// scaled so that the wider side spans 0 to 1 (every point at 0 when they all coincide).
pub fn project(positions: &[[f64; 3]]) -> Vec<[f64; 2]> {
    let range = |k: usize| {
        let (lo, hi) = positions
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[k]), hi.max(p[k]))
            });
        (lo, hi)
    };
    let spread = |k: usize| {
        let (lo, hi) = range(k);
        hi - lo
    };
    let drop = (0..3)
        .rev()
        .min_by(|&a, &b| spread(a).total_cmp(&spread(b)))
        .unwrap_or(2);
    let [a, b] = match drop {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    };
    let ((a0, _), (_, b1)) = (range(a), range(b));
    let span = spread(a).max(spread(b));
    let scale = if span > 0.0 { 1.0 / span } else { 0.0 };
    positions
        .iter()
        .map(|p| [(p[a] - a0) * scale, (b1 - p[b]) * scale])
        .collect()
}
