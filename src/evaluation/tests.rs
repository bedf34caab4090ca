//! Unit tests of the protocol: presentation order, splits, figures.
use super::*;
use crate::tactile::RawSlice;

fn toy(classes: usize, trials: u32) -> Dataset {
    let mut grasps = Vec::new();
    for c in 0..classes {
        for trial in 1..=trials {
            grasps.push(Grasp {
                class: format!("c{c}"),
                trial,
                slices: vec![
                    RawSlice {
                        encoders: vec![0.0; 9],
                        taxels: vec![vec![240.0; 12]; 5]
                    };
                    3
                ],
            });
        }
    }
    Dataset::new(grasps)
}

#[test]
fn order_is_one_per_class_then_stratified_rounds() {
    let d = toy(3, 4);
    let (p1, p2) = presentation_order(&d, &mut SplitMix64::new(1));
    let class = |i: &usize| d.grasps()[*i].class.clone();
    let mut c1: Vec<String> = p1.iter().map(class).collect();
    c1.sort();
    assert_eq!(c1, ["c0", "c1", "c2"]);
    assert_eq!(p2.len(), 9);
    for round in p2.chunks(3) {
        let mut c: Vec<String> = round.iter().map(class).collect();
        c.sort();
        assert_eq!(c, ["c0", "c1", "c2"]);
    }
    let mut all: Vec<usize> = p1.iter().chain(&p2).copied().collect();
    all.sort();
    assert_eq!(all, (0..12).collect::<Vec<_>>());
}

#[test]
fn accuracy_helpers() {
    let hits = [
        true, false, true, true, true, true, false, true, true, true, true,
    ];
    let a = accuracies(&hits, &[[true, false, true]; 11]);
    assert!((a.all - 9.0 / 11.0).abs() < 1e-15);
    assert_eq!(a.final20, 1.0); // last 3 trials
    assert_eq!(a.first, [1.0, 0.0, 1.0]);
    assert_eq!(a.blocks, [0.8, 1.0]);
    assert_eq!(first_part_len(10, 0.2), 2);
    assert_eq!(first_part_len(4, 0.2), 2);
    assert_eq!(first_part_len(24, 0.3), 8);
    assert_eq!(first_part_len(1, 0.3), 1);
    assert_eq!(mean_sd(&[1.0, 3.0]), (2.0, 2f64.sqrt()));
}
