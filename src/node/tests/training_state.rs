//! Experts in memory without their training state: they classify as before, learn from their
//! files as if they had kept it, and a file that cannot give it back refuses the label.

use super::*;
use crate::model_file::{encode, file_name};
use crate::node::store::{ModelStore, Opened};

fn config() -> Config {
    Config::from_yaml("expert: {capacity: 20}").unwrap()
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stork-released-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A node on the model directory `dir`, opened as `stork node` opens it.
fn open(dir: &std::path::Path) -> NodeCore<ModelStore> {
    let config = config();
    let hand = config.features().hand().layout();
    let released = Some(config.prediction_precision());
    let Opened {
        store,
        experts,
        grasps,
        rejected,
    } = ModelStore::open(dir, &hand, 0.0, released).unwrap();
    assert!(rejected.is_empty(), "{rejected:?}");
    let (core, left_out) = NodeCore::new(&config, store, experts, grasps);
    assert!(left_out.is_empty());
    core
}

fn released<S: ExpertStore>(core: &NodeCore<S>) -> Vec<&str> {
    core.pipeline().classifier().registry().released().collect()
}

/// Posteriors and decisions as text (the same text is the same bits).
fn shown(out: &[Output]) -> Vec<String> {
    out.iter()
        .filter(|o| matches!(o, Output::Posterior(_) | Output::Decision(_)))
        .map(|o| format!("{o:?}"))
        .collect()
}

/// The expert files of `core`'s classes as a node that kept every training state writes them.
fn files_of(core: &NodeCore<MemoryStore>) -> Vec<Vec<u8>> {
    let hand = config().features().hand().layout();
    let experts = core.pipeline().classifier().registry().experts();
    experts.iter().map(|e| encode(e, &hand)).collect()
}

#[test]
fn experts_without_training_state_decide_and_learn_as_experts_that_kept_it() {
    let dir = tmpdir("same");
    let mut kept = node();
    let mut node_a = open(&dir);
    let lessons = [
        (1, 0.0, "book"),
        (2, 1.0, "lotion"),
        (3, 0.1, "book"),
        (4, 0.9, "lotion"),
    ];
    for (id, k, label) in lessons {
        let t0 = 10.0 * id as f64;
        let (a, b) = (grasp(&mut node_a, id, k, t0), grasp(&mut kept, id, k, t0));
        assert_eq!(shown(&a), shown(&b));
        let (a, b) = (node_a.label(id, label), kept.label(id, label));
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        // What it learned is in its file; in memory only what it predicts with.
        assert_eq!(
            released(&node_a),
            ["book", "lotion"][..released(&node_a).len()]
        );
        assert!(released(&kept).is_empty());
    }
    let on_disk = |labels: &[&str]| -> Vec<Vec<u8>> {
        let read = |l: &&str| std::fs::read(dir.join(file_name(l))).unwrap();
        labels.iter().map(read).collect()
    };
    assert_eq!(on_disk(&["book", "lotion"]), files_of(&kept));
    let (p, t, _) = node_a.pipeline().classifier().registry().experts()[0].memory_bytes();
    assert!(p > 0 && t == 0, "prediction {p} bytes, training {t}");

    // After a restart, the experts as opened decide and learn the same.
    drop(node_a);
    let mut node_a = open(&dir);
    assert_eq!(released(&node_a), ["book", "lotion"]);
    let (a, b) = (
        grasp(&mut node_a, 5, 0.05, 60.0),
        grasp(&mut kept, 5, 0.05, 60.0),
    );
    assert_eq!(shown(&a), shown(&b));
    node_a.label(5, "book").unwrap();
    kept.label(5, "book").unwrap();
    assert_eq!(on_disk(&["book", "lotion"]), files_of(&kept));
    assert_eq!(released(&node_a), ["book", "lotion"]);
    // Saving every expert writes those that hold their training state; the others are saved.
    assert_eq!(node_a.save().unwrap(), 2);
    assert_eq!(on_disk(&["book", "lotion"]), files_of(&kept));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_file_that_cannot_give_back_the_training_state_refuses_the_label_and_changes_nothing() {
    let dir = tmpdir("damaged");
    let mut core = open(&dir);
    grasp(&mut core, 1, 0.0, 10.0);
    core.label(1, "book").unwrap();
    grasp(&mut core, 2, 1.0, 20.0);
    core.label(2, "lotion").unwrap();
    let path = dir.join(file_name("book"));
    let good = std::fs::read(&path).unwrap();
    let mut bad = good.clone();
    let n = bad.len();
    bad[n / 2] ^= 1;
    std::fs::write(&path, &bad).unwrap();

    let before = shown(&grasp(&mut core, 3, 0.1, 30.0));
    let refused = core.label(3, "book").unwrap_err();
    assert_eq!(refused.reason().code(), "not_loaded");
    let message = error_chain(&refused);
    assert!(
        message.contains("training state could not be read") && message.contains("CRC-32"),
        "{message}"
    );
    assert_eq!(
        std::fs::read(&path).unwrap(),
        bad,
        "the file is left as it is"
    );
    let registry = core.pipeline().classifier().registry();
    assert_eq!(registry.experts()[0].grasps_learned(), 1);
    assert_eq!(released(&core), ["book", "lotion"]);
    // It still classifies, and the grasp can be labelled once the file is good.
    let again = shown(&grasp(&mut core, 4, 0.1, 40.0));
    assert_eq!(before.len(), again.len());
    assert!(again.iter().any(|o| o.starts_with("Decision")), "{again:?}");
    std::fs::write(&path, &good).unwrap();
    core.label(3, "book").unwrap();
    assert_eq!(
        core.pipeline().classifier().registry().experts()[0].grasps_learned(),
        2
    );

    // A file that holds another expert than the one in memory is not taken either.
    let other = std::fs::read(&path).unwrap();
    std::fs::write(&path, &good).unwrap();
    let refused = core.label(4, "book").unwrap_err();
    assert_eq!(refused.reason().code(), "not_loaded");
    assert!(
        error_chain(&refused).contains("not the one in memory"),
        "{}",
        error_chain(&refused)
    );
    std::fs::write(&path, &other).unwrap();
    core.label(4, "book").unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_thousand_experts_on_disk_open_without_their_training_state_classify_and_learn() {
    // Ten experts learned from grasps, each copied under a hundred names, all saved.
    let mut teacher = node();
    for k in 0..10 {
        grasp(&mut teacher, k + 1, k as f64 * 0.3, 10.0 * (k + 1) as f64);
        teacher.label(k + 1, &format!("base{k}")).unwrap();
    }
    let bases = teacher
        .pipeline()
        .classifier()
        .registry()
        .experts()
        .to_vec();
    let dir = tmpdir("thousand");
    {
        let hand = config().features().hand().layout();
        let Opened { store, .. } = ModelStore::open(&dir, &hand, 0.0, None).unwrap();
        for i in 0..1000 {
            let base = &bases[i % 10];
            let e = Expert::new(&format!("class{i:04}"), base.model().clone()).unwrap();
            store.save(&e).unwrap();
        }
    }
    let mut core = open(&dir);
    assert_eq!(core.num_classes(), 1000);
    assert_eq!(released(&core).len(), 1000);
    let experts = core.pipeline().classifier().registry().experts();
    let (hot, training, _) = experts[0].memory_bytes();
    let whole = bases[0].memory_bytes();
    assert!(
        training == 0 && hot < whole.0 + whole.1,
        "{hot} + {training} bytes of {whole:?}"
    );

    // It classifies with every expert, and learns a label into a class read back from its file.
    let out = grasp(&mut core, 100, 0.6, 200.0);
    let posterior = out.iter().rev().find_map(|o| match o {
        Output::Posterior(p) => Some(p),
        _ => None,
    });
    assert_eq!(posterior.expect("a posterior").classes.len(), 1000);
    assert!(out.iter().any(|o| matches!(o, Output::Decision(_))));
    core.label(100, "class0002").unwrap();
    let registry = core.pipeline().classifier().registry();
    let i = registry.index_of("class0002").unwrap();
    assert_eq!(registry.experts()[i].grasps_learned(), 1);
    assert_eq!(released(&core).len(), 1000);
    drop(core);

    // Opened again: the label is in its file; a file whose prediction section is damaged is
    // moved aside, the others load.
    let path = dir.join(file_name("class0500"));
    let mut bytes = std::fs::read(&path).unwrap();
    let head = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
    bytes[12 + 12 + head + 12 + 5] ^= 4;
    std::fs::write(&path, bytes).unwrap();
    let hand = config().features().hand().layout();
    let opened = ModelStore::open(&dir, &hand, 0.0, Some(config().prediction_precision())).unwrap();
    assert_eq!((opened.experts.len(), opened.rejected.len()), (999, 1));
    assert!(opened.rejected[0].path.ends_with(file_name("class0500")));
    let learned = opened
        .experts
        .iter()
        .find(|e| e.name() == "class0002")
        .unwrap();
    assert_eq!(learned.grasps_learned(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}
