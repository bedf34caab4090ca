use super::*;

/// Window of `tau` slots of `d` values at step `s` of a stream (zeros before its start).
fn window(d: usize, tau: usize, s: usize) -> Vec<f64> {
    (0..tau)
        .flat_map(|j| match s.checked_sub(j) {
            Some(t) => (0..d).map(|c| (t * d + c) as f64 + 1.0).collect(),
            None => vec![0.0; d],
        })
        .collect()
}

/// Runs the kernel's part of a prediction: assigns `x` and fills what is pending with
/// placeholder distances (the first value of the window's input). Returns how many inputs
/// needed distances.
fn predict(inputs: &mut DistinctInputs, x: &[f64]) -> usize {
    predict_with(inputs, x, |key, _, _| key[0])
}

/// [`predict`] with the distances `distance` gives (the window's input, the table, the row).
fn predict_with(
    inputs: &mut DistinctInputs,
    x: &[f64],
    distance: impl Fn(&[f64], &BasisSet, usize) -> f64,
) -> usize {
    let new = inputs.assign(x, |_| true).expect("accepted");
    let mut computed = 0;
    while let Some((table, rows, key, dist)) = inputs.next_pending() {
        for (row, v) in dist[..rows].iter_mut().enumerate() {
            *v = distance(key, table, row);
        }
        computed += 1;
    }
    assert_eq!(new, computed, "assign counts what it leaves pending");
    computed
}

#[test]
fn each_input_of_consecutive_windows_is_kept_once() {
    let (d, tau) = (2, 3);
    let mut basis = BasisSet::new(10, d * tau);
    for s in 0..10 {
        basis.set(s, &window(d, tau, s));
    }
    let mut inputs = DistinctInputs::new(10, d, tau);
    inputs.rebuild(&basis, 6);
    // Inputs 0..5 and the zero input.
    assert_eq!(inputs.rows(), 7);
    let zero = inputs.index[10];
    assert_eq!(
        inputs.index[2 * 10 + 1],
        zero,
        "slot 2 of step 1 holds a zero"
    );
    assert_eq!(inputs.index[3], inputs.index[2 * 10 + 5], "input 3");
    inputs.rebuild(&basis, 10);
    assert_eq!(inputs.rows(), 11);
}

#[test]
fn consecutive_windows_hold_runs_of_rows() {
    let (d, tau, slots) = (2, 3, 4 * LANES);
    // Windows of a stream past its start (no zero inputs): each slot's rows run on by one
    // from one basis vector to the next.
    let mut basis = BasisSet::new(slots, d * tau);
    for b in 0..slots {
        basis.set(b, &window(d, tau, b + tau));
    }
    let mut inputs = DistinctInputs::new(slots, d, tau);
    let whole = 3 * LANES + 2;
    inputs.rebuild(&basis, whole);
    let runs = |inputs: &DistinctInputs, j: usize| {
        let blocks = inputs.blocks;
        inputs.runs[j * blocks..(j + 1) * blocks].to_vec()
    };
    for j in 0..tau {
        let (index, runs) = (&inputs.index[j * slots..], runs(&inputs, j));
        for c in 0..3 {
            assert_eq!(runs[c], index[c * LANES], "slot {j} block {c}");
        }
        assert_eq!(runs[3], NO_RUN, "a partial block is no run");
    }
    // Two basis vectors swapped: their block is no run, the others still are.
    basis.set(LANES + 2, &window(d, tau, LANES + 3 + tau));
    basis.set(LANES + 3, &window(d, tau, LANES + 2 + tau));
    inputs.rebuild(&basis, whole);
    for j in 0..tau {
        let runs = runs(&inputs, j);
        assert_eq!(
            (runs[0] != NO_RUN, runs[1], runs[2] != NO_RUN),
            (true, NO_RUN, true)
        );
    }
}

/// A placeholder distance between an input and a row: tells every pair apart.
fn tag(key: &[f64], table: &BasisSet, row: usize) -> f64 {
    key[0] * 1e4 + table.get(row, 0)
}

#[test]
fn compacting_drops_dead_rows_and_keeps_the_distances() {
    let (d, tau, slots) = (2, 3, 2 * LANES);
    let mut basis = BasisSet::new(slots, d * tau);
    for b in 0..slots {
        basis.set(b, &window(d, tau, b + tau));
    }
    let mut inputs = DistinctInputs::new(slots, d, tau);
    inputs.rebuild(&basis, slots);
    let live = inputs.rows();
    let mut changes = BasisChanges::all();
    changes.clear();
    let x = window(d, tau, 500);
    predict_with(&mut inputs, &x, tag);
    // Basis vectors written over with windows of another stream, two per step: each step
    // leaves rows no basis vector holds, until the table has doubled and is compacted.
    let mut compacted = false;
    for step in 0..4 * slots {
        for b in [step % slots, (step * 7 + 3) % slots] {
            basis.set(b, &window(d, tau, 1000 + 3 * step + b));
            changes.mark(b);
        }
        let before = inputs.rows();
        inputs.update(&basis, slots, &mut changes, tag);
        compacted |= inputs.rows() < before;
        // Every slot of every basis vector holds its own input.
        for b in 0..slots {
            for j in 0..tau {
                let row = inputs.index[j * slots + b] as usize;
                for c in 0..d {
                    assert_eq!(inputs.table.get(row, c), basis.get(b, j * d + c));
                }
            }
        }
        // The window's inputs keep their distances, to the rows that hold them now.
        assert_eq!(inputs.assign(&x, |_| true), Some(0), "step {step}");
        for j in 0..tau {
            let (dist, index, _) = inputs.slot(j);
            for &row in &index[..slots] {
                let want = tag(&x[j * d..(j + 1) * d], &inputs.table, row as usize);
                assert_eq!(dist[row as usize], want, "step {step} slot {j}");
            }
        }
    }
    assert!(compacted, "the table was compacted");
    assert!(inputs.rows() <= 2 * live.max(tau * LANES) + 2 * tau);
    // Consecutive windows again: their runs come back.
    for b in 0..slots {
        basis.set(b, &window(d, tau, 2000 + b));
        changes.mark(b);
        inputs.update(&basis, slots, &mut changes, tag);
    }
    let runs = &inputs.runs[..inputs.blocks];
    assert!(runs.iter().any(|r| *r != NO_RUN), "{runs:?}");
    predict_with(&mut inputs, &x, tag);
    assert_eq!(inputs.assign(&x, |_| true), Some(0));
}

#[test]
fn distances_are_kept_while_the_window_moves_on() {
    let (d, tau) = (2, 3);
    let basis = BasisSet::new(4, d * tau);
    let mut inputs = DistinctInputs::new(4, d, tau);
    inputs.rebuild(&basis, 1);
    // The first window: one input and twice the zero input.
    assert_eq!(predict(&mut inputs, &window(d, tau, 0)), 2);
    assert_eq!(predict(&mut inputs, &window(d, tau, 0)), 0);
    for s in 1..6 {
        let x = window(d, tau, s);
        assert_eq!(predict(&mut inputs, &x), 1, "step {s}");
        // Each slot reads the distances of its own input.
        for j in 0..tau {
            assert_eq!(inputs.slot(j).0[0], x[j * d], "step {s} slot {j}");
        }
    }
    // A state unrelated to the last: all its inputs new; the same again: none.
    let far = window(d, tau, 20);
    assert_eq!(predict(&mut inputs, &far), 3);
    assert_eq!(predict(&mut inputs, &far), 0);
    // A refused assignment keeps what was kept.
    let mut refused = 0;
    let none = inputs.assign(&window(d, tau, 30), |new| {
        refused = new;
        false
    });
    assert_eq!((none, refused), (None, 3));
    assert_eq!(predict(&mut inputs, &far), 0);
    // A rebuild forgets the distances.
    inputs.rebuild(&basis, 1);
    assert_eq!(predict(&mut inputs, &far), 3);
}
