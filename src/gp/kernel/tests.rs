use super::*;
use crate::gp::params::StorkParams;

fn kernel(dim: usize, tau: usize, l: Vec<f64>, rho: f64, sf2: f64) -> RecursiveArdKernel {
    let p = StorkParams {
        input_dim: dim,
        output_dim: 1,
        tau,
        capacity: 4,
        length_scales: l,
        rho,
        signal_variance: sf2,
        noise_variance: 0.1,
        novelty_eps: 1e-4,
    };
    RecursiveArdKernel::new(&p.validate().unwrap())
}

/// Paper eq. 14 written out literally: two exponentials per slot, oldest slot first.
fn direct(x: &[f64], z: &[f64], dim: usize, tau: usize, l: &[f64], rho: f64, sf2: f64) -> f64 {
    let mut k = 1.0;
    for j in (0..tau).rev() {
        let mut quad = 0.0;
        for i in 0..dim {
            quad += (x[j * dim + i] - z[j * dim + i]).powi(2) / l[i].powi(2);
        }
        k = (-0.5 * quad).exp() * ((k - 1.0) / rho.powi(2)).exp();
    }
    sf2 * k
}

fn states(dim: usize, tau: usize) -> (Vec<f64>, Vec<f64>) {
    let x = (0..dim * tau).map(|i| (i as f64 * 0.37).sin()).collect();
    let z = (0..dim * tau)
        .map(|i| (i as f64 * 0.91 + 0.3).cos())
        .collect();
    (x, z)
}

#[test]
fn matches_direct_formula() {
    let l = vec![0.7, 1.3, 2.1];
    let k = kernel(3, 4, l.clone(), 0.9, 1.7);
    let (x, z) = states(3, 4);
    let want = direct(&x, &z, 3, 4, &l, 0.9, 1.7);
    assert!((k.eval(&x, &z) - want).abs() <= 1e-14 * want);
    assert_eq!(k.eval(&x, &x), 1.7);
    assert_eq!(k.self_value(), 1.7);
}

#[test]
fn tau_one_is_the_squared_exponential() {
    let k = kernel(2, 1, vec![0.5], 0.3, 2.0);
    let (x, z) = ([0.1, -0.4], [0.6, 0.2]);
    let want = 2.0 * (-0.5 * ((0.5f64 / 0.5).powi(2) + (0.6f64 / 0.5).powi(2))).exp();
    assert!((k.eval(&x, &z) - want).abs() < 1e-15);
}

#[test]
fn vector_matches_pairwise() {
    let k = kernel(2, 3, vec![0.8, 1.5], 0.95, 1.2);
    let mut basis = BasisSet::new(20, 6);
    let rows: Vec<Vec<f64>> = (0..19)
        .map(|r| (0..6).map(|c| ((r * 6 + c) as f64 * 0.77).sin()).collect())
        .collect();
    for (r, b) in rows.iter().enumerate() {
        basis.set(r, b);
    }
    let (x, _) = states(2, 3);
    for n in [0, 5, 8, 19] {
        let mut out = vec![f64::NAN; 20];
        k.vector_into(&x, &basis, n, &mut out);
        for (r, b) in rows.iter().enumerate().take(n) {
            assert_eq!(out[r].to_bits(), k.eval(&x, b).to_bits());
        }
        assert!(out[n..].iter().all(|v| v.is_nan()));
    }
}

#[test]
fn single_precision_vector_is_close_to_the_exact_one() {
    let (d, tau, rows) = (3, 4, 70);
    let mut basis = BasisSet::new(rows + 1, d * tau);
    let vectors: Vec<Vec<f64>> = (0..rows)
        .map(|r| {
            (0..d * tau)
                .map(|c| ((r * 12 + c) as f64 * 0.77).sin())
                .collect()
        })
        .collect();
    for (r, b) in vectors.iter().enumerate() {
        basis.set(r, b);
    }
    for l in [vec![0.8, 1.5, 0.3], vec![0.6]] {
        let k = kernel(d, tau, l, 0.95, 1.2);
        let (x, _) = states(d, tau);
        let mut work = vec![f64::NAN; k.single_scratch_len()];
        for n in [0, 1, 8, 9, 31, 32, 33, 70] {
            let (mut exact, mut single) = (vec![f64::NAN; rows + 1], vec![f64::NAN; rows + 1]);
            k.vector_into(&x, &basis, n, &mut exact);
            k.vector_into_single(&x, &basis, n, &mut single, &mut work);
            for (e, s) in exact[..n].iter().zip(&single) {
                assert!((e - s).abs() <= 1e-9 * e, "n {n}: {s} vs {e}");
            }
            assert!(single[n..].iter().all(|v| v.is_nan()));
        }
    }
}

/// Window states of `tau` inputs of `d` values over a stream (newest first, zeros before
/// the stream's start), one per step.
fn stream_windows(d: usize, tau: usize, steps: usize, seed: f64) -> Vec<Vec<f64>> {
    let input = |t: usize| -> Vec<f64> {
        (0..d)
            .map(|c| ((t * d + c) as f64 * 0.61 + seed).sin())
            .collect()
    };
    (0..steps)
        .map(|s| {
            (0..tau)
                .flat_map(|j| match s.checked_sub(j) {
                    Some(t) => input(t),
                    None => vec![0.0; d],
                })
                .collect()
        })
        .collect()
}

#[test]
fn distinct_vector_is_bit_identical_to_the_single_one() {
    let (d, tau, rows) = (3, 4, 70);
    // Consecutive windows of two streams (inputs shared), then unrelated states.
    let mut vectors = stream_windows(d, tau, 30, 0.0);
    vectors.extend(stream_windows(d, tau, 25, 2.0));
    vectors.extend((0..rows - 55).map(|r| {
        (0..d * tau)
            .map(|c| ((r * 12 + c) as f64 * 0.77).cos())
            .collect()
    }));
    let mut basis = BasisSet::new(rows + 1, d * tau);
    for (r, b) in vectors.iter().enumerate() {
        basis.set(r, b);
    }
    // Only unrelated states: the distinct inputs are all of them.
    let mut unrelated = BasisSet::new(rows + 1, d * tau);
    for r in 0..rows {
        let v: Vec<f64> = (0..d * tau)
            .map(|c| ((r * 12 + c) as f64 * 0.43).cos())
            .collect();
        unrelated.set(r, &v);
    }
    // The windows the prediction sees: a stream over basis inputs, a new stream, a jump
    // back, the same state twice.
    let mut queries = stream_windows(d, tau, 12, 0.0);
    queries.extend(stream_windows(d, tau, 9, 5.0));
    queries.push(vectors[40].clone());
    queries.push(vectors[40].clone());
    queries.push(vectors[60].clone());
    for l in [vec![0.8, 1.5, 0.3], vec![0.6]] {
        let k = kernel(d, tau, l, 0.95, 1.2);
        let mut work = vec![f64::NAN; k.single_scratch_len()];
        for (n, basis) in [0, 1, 8, 31, 33, 55, 70]
            .into_iter()
            .map(|n| (n, &basis))
            .chain([(9, &unrelated), (70, &unrelated)])
        {
            let mut inputs = DistinctInputs::new(rows + 1, d, tau);
            inputs.rebuild(basis, n);
            // Each stream's inputs once, the zero input once, the unrelated states' all.
            let distinct = match n {
                _ if std::ptr::eq(basis, &unrelated) => n * tau,
                0 => 0,
                1..=55 => n + 1,
                _ => 56 + (n - 55) * tau,
            };
            assert_eq!(inputs.rows(), distinct, "n {n}");
            for x in &queries {
                let (mut single, mut distinct) =
                    (vec![f64::NAN; rows + 1], vec![f64::NAN; rows + 1]);
                k.vector_into_single(x, basis, n, &mut single, &mut work);
                // A last group of fewer blocks gives each basis vector the bits of a whole
                // group.
                let mut whole = vec![f64::NAN; rows + 1];
                k.vector_into_single(x, basis, rows, &mut whole, &mut work);
                for (s, w) in single[..n].iter().zip(&whole) {
                    assert_eq!(s.to_bits(), w.to_bits(), "n {n}");
                }
                k.vector_into_distinct(x, Some(basis), n, &mut inputs, (&mut distinct, &mut work));
                for (s, t) in single[..n].iter().zip(&distinct) {
                    assert_eq!(s.to_bits(), t.to_bits(), "n {n}");
                }
                assert!(distinct[n..].iter().all(|v| v.is_nan()));
            }
        }
    }
}

#[test]
fn exact_distinct_vector_is_bit_identical_through_basis_changes() {
    use crate::gp::distinct::BasisChanges;
    let (d, tau, capacity) = (3, 4, 21);
    let k = kernel(d, tau, vec![0.8, 1.5, 0.3], 0.95, 1.2);
    let distance =
        |key: &[f64], table: &BasisSet, row: usize| k.half_distance_to_row(key, table, row);
    let (mut basis, decoy) = (
        BasisSet::new(capacity + 1, d * tau),
        BasisSet::new(capacity + 1, d * tau),
    );
    let mut inputs = DistinctInputs::new(capacity + 1, d, tau);
    let mut changes = BasisChanges::all();
    let (mut n, mut lcg) = (0, 7u64);
    let mut next = |m: usize| {
        lcg = lcg
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (lcg >> 33) as usize % m
    };
    // A stream of 600 steps, jumping to unrelated states now and then, as the one-step
    // protocol sees it: predict, then train (a new basis vector while below capacity, past
    // it one more and a deletion that moves it into the deleted slot, or no change). Where
    // the table holds more than twice as many rows as there are basis vectors, a window
    // whose inputs are all new has its kernel vector computed from the basis.
    let stream = stream_windows(d, tau, 600, 0.3);
    let (mut jumps, mut cleared, mut used_table) = (0, 0, 0);
    let (mut run, mut longest, mut overflowed) = (0, 0, 0);
    for (s, window) in stream.iter().enumerate() {
        let jump = s % 97 == 50;
        let x: Vec<f64> = if jump {
            jumps += 1;
            (0..d * tau).map(|c| ((s * 31 + c) as f64).cos()).collect()
        } else {
            window.clone()
        };
        inputs.update(&basis, n, &mut changes, distance);
        let (mut want, mut got) = (vec![f64::NAN; capacity + 1], vec![f64::NAN; capacity + 1]);
        k.vector_into(&x, &basis, n, &mut want);
        // With at most twice as many rows as basis vectors, the kernel vector must come
        // from the table: the decoy basis (zeros) is only read by the fallback.
        let must = n > 0 && inputs.rows() <= 2 * n;
        let fallback = if must { &decoy } else { &basis };
        let from_table = k.vector_into_exact_distinct(&x, fallback, n, &mut inputs, &mut got);
        assert!(from_table || !must, "step {s}");
        used_table += usize::from(from_table);
        // A stream at capacity reads the table again within `tau` steps of falling back
        // (twice that if the table is rebuilt meanwhile).
        run = if from_table || jump || n < capacity {
            0
        } else {
            run + 1
        };
        longest = longest.max(run);
        for (w, g) in want[..n].iter().zip(&got) {
            assert_eq!(w.to_bits(), g.to_bits(), "step {s}, {n} basis vectors");
        }
        assert!(got[n..].iter().all(|v| v.is_nan()));
        match next(5) {
            _ if s % 211 == 100 => {
                n = 0;
                changes.mark_all();
                cleared += 1;
            }
            // More writes than the changes list counts: the table is rebuilt.
            _ if s % 89 == 60 && n > 6 => {
                for b in 0..6 {
                    basis.set(b, &stream[(s + 7 * b) % stream.len()]);
                    changes.mark(b);
                }
                overflowed += 1;
            }
            0 => {}
            _ if n < capacity => {
                basis.set(n, &x);
                changes.mark(n);
                n += 1;
            }
            _ => {
                basis.set(n, &x);
                changes.mark(n);
                // Random deletions scatter the basis over the stream; deleting the oldest
                // keeps it consecutive windows (few rows, each block a run).
                let i = if s < 300 { next(n + 1) } else { (s - 300) % n };
                if i != n {
                    basis.copy_slot(n, i);
                    changes.mark(i);
                }
            }
        }
    }
    // The stream at capacity fell back to the basis (after the table was rebuilt) and each
    // time read the table again within `tau` steps: no rebuild falls inside such a run here,
    // which would allow twice that.
    assert!(
        (1..=tau).contains(&longest),
        "{longest} steps in a row from the basis at capacity"
    );
    // Both the table and the fallback ran.
    assert!(
        jumps >= 5 && cleared >= 2 && overflowed >= 4,
        "{jumps} jumps, {cleared} clears, {overflowed} overflows"
    );
    assert!(
        (300..590).contains(&used_table),
        "{used_table} from the table"
    );
}

#[test]
fn derivatives_match_central_differences() {
    let l = vec![0.7, 1.3];
    let (rho, sf2) = (0.9, 1.4);
    let (x, z) = states(2, 4);
    let k = kernel(2, 4, l.clone(), rho, sf2);
    let mut dl = vec![0.0; 2];
    let (val, drho, dsf2) = k.eval_with_gradients(&x, &z, &mut dl);
    assert!((val - k.eval(&x, &z)).abs() < 1e-15);
    let h = 1e-6;
    for i in 0..2 {
        let (mut up, mut down) = (l.clone(), l.clone());
        up[i] += h;
        down[i] -= h;
        let fd = (kernel(2, 4, up, rho, sf2).eval(&x, &z)
            - kernel(2, 4, down, rho, sf2).eval(&x, &z))
            / (2.0 * h);
        assert!(
            (dl[i] - fd).abs() < 1e-7 * fd.abs().max(1e-3),
            "dl{i} {} vs {fd}",
            dl[i]
        );
    }
    let fd = (kernel(2, 4, l.clone(), rho + h, sf2).eval(&x, &z)
        - kernel(2, 4, l.clone(), rho - h, sf2).eval(&x, &z))
        / (2.0 * h);
    assert!(
        (drho - fd).abs() < 1e-7 * fd.abs().max(1e-3),
        "drho {drho} vs {fd}"
    );
    let fd = (kernel(2, 4, l.clone(), rho, sf2 + h).eval(&x, &z)
        - kernel(2, 4, l, rho, sf2 - h).eval(&x, &z))
        / (2.0 * h);
    assert!((dsf2 - fd).abs() < 1e-7);
}
