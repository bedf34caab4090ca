//! The training step of [`SparseOnlineGp`]: its checks and refusals, the first point, the full
//! update with the deletion past capacity and the sparse (projected) update, each written for
//! `S = C + Q` (see the module docs of [`sogp`](super)).

use super::health::report;
use super::{Latent, Refusal, SparseOnlineGp, TrainOutcome};
use crate::gp::packed::{difference_col, full_update_pass, SymPacked, UpdateCoefs};

impl SparseOnlineGp {
    /// Training from the prepared kernel vector of `x` (see [`SparseOnlineGp::train`]); `keep`:
    /// keeping `C` current (see [`SparseOnlineGp::train_keeping_predictor`]).
    pub(crate) fn train_prepared_with(&mut self, x: &[f64], y: &[f64], keep: bool) -> TrainOutcome {
        assert_eq!(y.len(), self.outputs, "target has the wrong dimension");
        self.need_training_state("training");
        if x.iter().chain(y).any(|v| !v.is_finite()) {
            report(
                &mut self.health.updates_refused,
                "non-finite input or target refused",
            );
            return TrainOutcome::Refused(Refusal::NonFiniteInput);
        }
        let kstar = self.kernel.self_value();
        let keep = keep && self.predictor.kept(true).is_some();
        self.c_fresh = false; // S and Q change below, unless the update is refused
        if self.n == 0 {
            self.first_point(x, y, kstar, keep);
            return TrainOutcome::First;
        }
        let n = self.n;
        let lat = self.latent();
        let denom = lat.s2 + self.noise;
        for (qv, (yv, m)) in self
            .scratch
            .qv
            .iter_mut()
            .zip(y.iter().zip(&self.scratch.mean))
        {
            *qv = (yv - m) / denom;
        }
        let sc = &self.scratch;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(lat.s2.is_finite() && finite(&sc.v[..n]) && finite(&sc.e[..n]) && finite(&sc.qv)) {
            report(
                &mut self.health.updates_refused,
                "non-finite update quantity refused",
            );
            return TrainOutcome::Refused(Refusal::NonFiniteUpdate);
        }
        if lat.gamma >= self.eps * kstar && lat.gamma > 0.0 {
            return match self.full_update(x, lat, denom, keep) {
                Some(deleted) => TrainOutcome::FullWithDeletion { deleted },
                None => TrainOutcome::Full,
            };
        }
        if lat.indefinite || !self.downdate_is_consistent(lat) {
            // The downdate of S would multiply the rounding in S: repeated, that feedback is how
            // the reference diverges.
            report(
                &mut self.health.updates_refused,
                "sparse update along an indefinite S refused",
            );
            return TrainOutcome::Refused(Refusal::Indefinite);
        }
        self.sparse_update(lat, denom, keep);
        TrainOutcome::Sparse
    }

    /// The first point: `alpha = y / (k* + s^2)`, `C = -1 / (k* + s^2)`, `Q = 1 / k*`.
    fn first_point(&mut self, x: &[f64], y: &[f64], kstar: f64, keep: bool) {
        let denom = kstar + self.noise;
        for (p, yv) in y.iter().enumerate() {
            self.alpha[(0, p)] = yv / denom;
        }
        // S = C + Q = 1/k* - 1/(k* + s^2), written without the cancellation.
        self.s.set(0, 0, self.noise / (kstar * denom));
        self.q.set(0, 0, 1.0 / kstar);
        self.set_basis_row(0, x);
        self.n = 1;
        if let Some(c) = self.predictor.kept(keep) {
            difference_col(c, &self.s, &self.q, 0);
            self.c_fresh = true;
        }
    }

    fn set_basis_row(&mut self, i: usize, x: &[f64]) {
        self.basis.set(i, x);
        self.changes.mark(i);
    }

    /// Full update (docs/algorithm.md §2): `x` becomes basis vector `n`; past capacity, the basis
    /// vector of lowest score is then deleted (returned).
    ///
    /// With `e = Q k`, `v = S k`, `C k = v - e`, `r = -1 / (s2 + noise)`:
    /// `Q <- [Q 0; 0 0] + e+ e+^T / gamma` with `e+ = [e; -1]`;
    /// `alpha <- [alpha; 0] + [C k; 1] q^T`; and `C <- [C 0; 0 0] + r [C k; 1][C k; 1]^T`,
    /// which for `S` reads `S <- [S 0; 0 0] + r w w^T - r (w e+^T + e+ w^T) + c e+ e+^T` with
    /// `w = [v; 0]` and `c = 1/gamma + r = (k^T S k + noise) / (gamma (s2 + noise))`.
    ///
    /// The deletion (docs/algorithm.md §2, *Capacity*) needs only the diagonal and one column of
    /// the updated `S` and `Q`, which are computed first (entry by entry as the update computes
    /// them), so the update and the deletion's rank-one terms go through `S` and `Q` in one
    /// pass, each entry written once.
    fn full_update(&mut self, x: &[f64], lat: Latent, denom: f64, keep: bool) -> Option<usize> {
        let n = self.n;
        let r = -1.0 / denom;
        let c = (lat.ks + self.noise) / (lat.gamma * denom);
        let gamma = lat.gamma;
        let g = 1.0 / gamma;
        let (v, e) = (&self.scratch.v[..n], &self.scratch.e[..n]);
        // alpha <- [alpha; 0] + [C k; 1] q^T
        let stride = self.alpha.nrows();
        let a = self.alpha.as_mut_slice();
        for (p, qp) in self.scratch.qv.iter().enumerate() {
            let col = &mut a[p * stride..p * stride + n + 1];
            for ((ai, vi), ei) in col.iter_mut().zip(v).zip(e) {
                *ai += (vi - ei) * qp;
            }
            col[n] = *qp;
        }
        // The updated entries (a, j) of S and Q; index n is the new basis vector.
        let s_new = |old: f64, a: usize, j: usize| match (a == n, j == n) {
            (false, false) => {
                old + (r * (v[a] * v[j]) - r * (v[a] * e[j] + e[a] * v[j]) + c * (e[a] * e[j]))
            }
            (true, true) => c,
            (true, false) => r * v[j] - c * e[j],
            (false, true) => r * v[a] - c * e[a],
        };
        let q_new = |old: f64, a: usize, j: usize| match (a == n, j == n) {
            (false, false) => old + g * (e[a] * e[j]),
            (true, true) => 1.0 / gamma,
            (true, false) => -e[j] / gamma,
            (false, true) => -e[a] / gamma,
        };
        let get =
            |m: &SymPacked, a: usize, j: usize| if a < n && j < n { m.get(a, j) } else { 0.0 };
        let deleted = (n + 1 > self.capacity).then(|| {
            // Scores |alpha_i|^2 / S_ii; a non-positive S_ii is a numerically broken basis
            // vector: delete it first.
            let mut best = (0, f64::INFINITY);
            for i in 0..=n {
                let a2: f64 = (0..self.outputs).map(|p| a[p * stride + i].powi(2)).sum();
                let d = s_new(get(&self.s, i, i), i, i);
                let score = if d > 0.0 { a2 / d } else { f64::NEG_INFINITY };
                if score < best.1 {
                    best = (i, score);
                }
            }
            best.0
        });
        // The deletion's columns (entry `i` zeroed so row and column `i` are left alone) and
        // the coefficients of its rank-one terms (0 for a term that cannot be applied).
        let (mut cs, mut cq) = (0.0, 0.0);
        let (col, qcol) = (&mut self.scratch.col, &mut self.scratch.qcol);
        if let Some(i) = deleted {
            for a in 0..=n {
                col[a] = s_new(get(&self.s, a, i), a, i);
                qcol[a] = q_new(get(&self.q, a, i), a, i);
            }
            let (sstar, qstar) = (col[i], qcol[i]);
            col[i] = 0.0;
            qcol[i] = 0.0;
            if sstar > 0.0 && sstar.is_finite() {
                cs = 1.0 / -sstar;
                // alpha <- alpha - S* alpha*^T / s*
                for p in 0..self.outputs {
                    let f = a[p * stride + i] / sstar;
                    for (aj, sj) in a[p * stride..p * stride + n + 1].iter_mut().zip(&col[..]) {
                        *aj -= sj * f;
                    }
                }
            } else {
                report(
                    &mut self.health.deletions_repaired,
                    "deletion with Q_ii + C_ii <= 0",
                );
                col[..=n].fill(0.0);
            }
            if qstar > 0.0 && qstar.is_finite() {
                cq = 1.0 / -qstar;
            } else {
                report(
                    &mut self.health.deletions_repaired,
                    "deletion with Q_ii <= 0",
                );
                qcol[..=n].fill(0.0);
            }
        }
        let (col, qcol) = (&self.scratch.col[..], &self.scratch.qcol[..]);
        let coefs = UpdateCoefs { r, c, g, cs, cq };
        let kept = self.predictor.kept(keep);
        full_update_pass(
            (&mut self.s, &mut self.q),
            kept,
            n,
            (v, e),
            (col, qcol),
            coefs,
        );
        for a in 0..=n {
            let sv = s_new(0.0, a, n) + cs * (col[a] * col[n]);
            let qv = q_new(0.0, a, n) + cq * (qcol[a] * qcol[n]);
            self.s.set(a, n, sv);
            self.q.set(a, n, qv);
        }
        if let Some(c) = self.predictor.kept(keep) {
            difference_col(c, &self.s, &self.q, n);
        }
        self.set_basis_row(n, x);
        match deleted {
            Some(i) => {
                self.n = n;
                if i != n {
                    self.basis.copy_slot(n, i);
                    self.changes.mark(i);
                    for p in 0..self.outputs {
                        self.alpha[(i, p)] = self.alpha[(n, p)];
                    }
                    self.s.move_index(n + 1, n, i);
                    self.q.move_index(n + 1, n, i);
                    if let Some(c) = self.predictor.kept(keep) {
                        c.move_index(n + 1, n, i);
                    }
                }
            }
            None => self.n = n + 1,
        }
        self.c_fresh = keep;
        deleted
    }

    /// Sparse (projected) update (docs/algorithm.md §2) with `s = C k + Q k = S k = v` and
    /// `eta = 1 / (1 + gamma r) = (s2 + noise) / (k^T S k + noise)`:
    /// `alpha <- alpha + eta v q^T`, `S <- S + eta r v v^T = S - v v^T / (k^T S k + noise)`.
    fn sparse_update(&mut self, lat: Latent, denom: f64, keep: bool) {
        let n = self.n;
        let d = lat.ks + self.noise;
        let eta = denom / d;
        let sc = &self.scratch;
        let v = &sc.v[..n];
        let stride = self.alpha.nrows();
        let a = self.alpha.as_mut_slice();
        for (p, qp) in sc.qv.iter().enumerate() {
            let f = eta * qp;
            for (ai, vi) in a[p * stride..p * stride + n].iter_mut().zip(v) {
                *ai += f * vi;
            }
        }
        // Q is unchanged: C = S - Q follows S column by column.
        let kept = self.predictor.kept(keep).map(|c| (&self.q, c));
        self.s.rank_one_with(n, -d, v, kept);
        self.c_fresh = keep;
    }

    /// Cauchy-Schwarz check of the sparse downdate `S - v v^T / (k^T S k + noise)`: for a
    /// positive semi-definite `S`, `v_i^2 = (e_i^T S k)^2 <= S_ii k^T S k`, so no diagonal
    /// entry can go negative. One that would (beyond rounding) shows `S` has drifted from
    /// definiteness along `k`.
    fn downdate_is_consistent(&self, lat: Latent) -> bool {
        let n = self.n;
        let tol = self.ks_rounding_bound();
        let d = lat.ks + self.noise;
        self.scratch.v[..n].iter().enumerate().all(|(i, vi)| {
            let sii = self.s.get(i, i);
            vi * vi / d <= sii * (1.0 + 1e-6) + tol
        })
    }
}
