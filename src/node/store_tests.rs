//! Tests of the model directory: experts and journalled grasps written, read, refused and moved aside.

use super::*;
use crate::classifier::ExpertRegistry;
use crate::config::Config;

/// The time the tests open a model directory at (seconds since the epoch).
const NOW: f64 = 1_800_000_000.5;

fn expert(label: &str) -> Expert {
    let cfg = Config::from_yaml("expert: {capacity: 10}").unwrap();
    let mut reg = ExpertRegistry::new(cfg.expert().clone());
    reg.get_or_create(label).unwrap();
    let grasp: Vec<Vec<f64>> = (0..5).map(|t| vec![t as f64 * 0.5; 34]).collect();
    reg.experts_mut()[0].learn_grasp(&grasp).unwrap();
    reg.forget(label).unwrap()
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stork-store-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

#[test]
fn saves_load_back_and_bad_files_are_moved_aside() {
    let dir = tmpdir("roundtrip");
    let Opened {
        store,
        experts,
        rejected,
        ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert!(experts.is_empty() && rejected.is_empty());
    let e = ModelStore::open(&dir, &HandLayout::icub(), NOW, None)
        .err()
        .expect("the directory is locked")
        .to_string();
    assert!(e.contains("in use by another stork process"), "{e}");
    for l in ["book", "blue bear", "lotion"] {
        store.save(&expert(l)).unwrap();
    }
    // Damage one file, cut another, leave a stale temporary file.
    let lotion = dir.join(file_name("lotion"));
    let mut bytes = fs::read(&lotion).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 1;
    fs::write(&lotion, bytes).unwrap();
    let book = dir.join(file_name("book"));
    let b = fs::read(&book).unwrap();
    fs::write(&book, &b[..b.len() - 3]).unwrap();
    fs::write(dir.join(".tmp-1-x.expert"), b"half").unwrap();
    fs::write(dir.join("notes.txt"), b"kept").unwrap();
    drop(store);

    let Opened {
        experts, rejected, ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert_eq!(
        experts.iter().map(|e| e.name()).collect::<Vec<_>>(),
        ["blue bear"]
    );
    assert_eq!(rejected.len(), 2);
    for r in &rejected {
        assert!(r.moved_to.exists() && !r.path.exists(), "{r:?}");
    }
    assert!(
        rejected.iter().any(|r| r.reason.contains("CRC-32")),
        "{rejected:?}"
    );
    assert!(
        rejected.iter().any(|r| r.reason.contains("cut short")),
        "{rejected:?}"
    );
    assert!(!dir.join(".tmp-1-x.expert").exists());
    assert!(dir.join("notes.txt").exists());

    let Opened {
        store,
        experts,
        rejected,
        ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert_eq!((experts.len(), rejected.len()), (1, 0));
    store.remove("blue bear").unwrap();
    store.remove("never there").unwrap();
    drop(store);
    let Opened { experts, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert!(experts.is_empty());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_directory_of_another_hand_is_refused_and_left_alone() {
    let dir = tmpdir("other-hand");
    let Opened { store, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    let path = store.save_file(&expert("book")).unwrap();
    fs::write(dir.join("bad.expert"), b"STORKEXP").unwrap();
    drop(store);
    let before = fs::read(&path).unwrap();
    let mut three = HandLayout::icub();
    three.name = "three_finger".into();
    three.patches.truncate(3);
    let err = ModelStore::open(&dir, &three, NOW, None)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("book.expert: expert learned with hand profile icub_right_hand (9 joints"),
        "{err}"
    );
    assert!(
        err.contains("the configuration's hand profile is three_finger (9 joints, 24 values"),
        "{err}"
    );
    assert_eq!(fs::read(&path).unwrap(), before);
    assert!(dir.join("bad.expert").exists(), "nothing is moved aside");
    let Opened {
        experts, rejected, ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert_eq!((experts.len(), rejected.len()), (1, 1));
    fs::remove_dir_all(&dir).unwrap();
}

/// A hand of the iCub's size (34 values) under other names.
fn same_size_hand() -> HandLayout {
    HandLayout {
        name: "shadow_lite".into(),
        joints: (0..9).map(|j| format!("j{j}")).collect(),
        patches: (0..5).map(|p| (format!("pad{p}"), 16)).collect(),
    }
}

fn journalled(seq: u64) -> JournalEntry {
    JournalEntry {
        seq,
        id: 100 + seq,
        record: crate::classifier::GraspRecord {
            observations: vec![vec![seq as f64; 34]; 3],
            ..Default::default()
        },
        labelling: None,
    }
}

/// Every file under `dir`, with its bytes.
fn contents(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    for sub in [dir.to_path_buf(), dir.join(GRASPS_DIR)] {
        for p in listing(&sub).unwrap().into_iter().filter(|p| p.is_file()) {
            let bytes = fs::read(&p).unwrap();
            files.push((p, bytes));
        }
    }
    files
}

#[test]
fn a_directory_of_another_hand_is_refused_naming_both_whatever_it_holds() {
    let other = same_size_hand();
    assert_eq!(other.obs_dim(), HandLayout::icub().obs_dim());
    for (case, experts, grasps) in [
        ("experts", true, false),
        ("journal", false, true),
        ("both", true, true),
    ] {
        let dir = tmpdir(&format!("other-hand-{case}"));
        let Opened { store, .. } = ModelStore::open(&dir, &other, NOW, None).unwrap();
        if experts {
            store.save(&expert("book")).unwrap();
        }
        if grasps {
            store.journal(&journalled(3)).unwrap();
        }
        drop(store);
        let before = contents(&dir);
        let err = ModelStore::open(&dir, &HandLayout::icub(), NOW, None)
            .err()
            .unwrap_or_else(|| panic!("{case}: opened"))
            .to_string();
        for words in [
            "with hand profile shadow_lite (9 joints, 34 values; patches pad0 16",
            "the configuration's hand profile is icub_right_hand (9 joints, 34 values",
            "give this hand its own model directory",
        ] {
            assert!(err.contains(words), "{case}: {err}");
        }
        let file = if experts { "book.expert" } else { "grasp-" };
        assert!(err.contains(file), "{case}: {err}");
        assert_eq!(contents(&dir), before, "{case}: nothing is touched");
        let Opened {
            experts: e,
            grasps: g,
            rejected,
            ..
        } = ModelStore::open(&dir, &other, NOW, None).unwrap();
        assert_eq!(
            (e.len(), g.len(), rejected.len()),
            (usize::from(experts), usize::from(grasps), 0),
            "{case}: its own hand opens it"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    // Experts of this hand do not vouch for a grasp of another one beside them (written
    // here by hand, as the experts keep a node of the other hand from opening it).
    let dir = tmpdir("other-hand-grasp-beside");
    let Opened { store, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    store.save(&expert("book")).unwrap();
    store.journal(&journalled(3)).unwrap();
    drop(store);
    let foreign = dir.join(GRASPS_DIR).join(grasp_journal::file_name(4));
    fs::write(&foreign, grasp_journal::encode(&journalled(4), &other)).unwrap();
    let before = contents(&dir);
    let err = ModelStore::open(&dir, &HandLayout::icub(), NOW, None)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains(
            "grasp-00000000000000000004.grasp: grasp journalled with hand profile shadow_lite"
        ),
        "{err}"
    );
    assert!(
        err.contains("the configuration's hand profile is icub_right_hand"),
        "{err}"
    );
    assert_eq!(contents(&dir), before);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_grasp_file_that_records_no_hand_is_moved_aside() {
    let dir = tmpdir("journal-v1");
    let Opened { store, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    store.journal(&journalled(2)).unwrap();
    store.journal(&journalled(5)).unwrap();
    drop(store);
    let old = dir.join(GRASPS_DIR).join(grasp_journal::file_name(2));
    let mut bytes = fs::read(&old).unwrap();
    bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
    fs::write(&old, bytes).unwrap();
    let Opened {
        grasps, rejected, ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert_eq!(grasps, vec![journalled(5)]);
    assert_eq!(rejected.len(), 1);
    assert_eq!(rejected[0].path, old);
    assert!(
        rejected[0]
            .reason
            .contains("layout version 1 records no hand profile"),
        "{rejected:?}"
    );
    assert!(rejected[0].moved_to.exists() && !old.exists());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_file_under_another_name_is_refused() {
    let dir = tmpdir("renamed");
    let Opened { store, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    let path = store.save_file(&expert("book")).unwrap();
    fs::rename(&path, dir.join(file_name("lotion"))).unwrap();
    drop(store);
    let Opened {
        experts, rejected, ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert!(experts.is_empty());
    assert!(
        rejected[0].reason.contains("holds class \"book\""),
        "{rejected:?}"
    );
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn journalled_grasps_load_back_in_order_and_bad_ones_are_moved_aside() {
    use crate::classifier::GraspRecord;
    let dir = tmpdir("journal");
    let Opened { store, grasps, .. } =
        ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert!(grasps.is_empty() && dir.join(GRASPS_DIR).is_dir());
    let entry = |seq: u64| JournalEntry {
        seq,
        id: 100 + seq,
        record: GraspRecord {
            observations: vec![vec![seq as f64; 34]; 3],
            ..GraspRecord::default()
        },
        labelling: None,
    };
    for seq in [11, 2, 7] {
        store.journal(&entry(seq)).unwrap();
    }
    store.unjournal(7).unwrap();
    store.unjournal(7).unwrap();
    let bad = dir.join(GRASPS_DIR).join(grasp_journal::file_name(30));
    fs::write(&bad, b"STORKGRS cut").unwrap();
    drop(store);
    let Opened {
        grasps, rejected, ..
    } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    assert_eq!(grasps, vec![entry(2), entry(11)]);
    assert_eq!(rejected.len(), 1);
    assert!(
        rejected[0].moved_to.exists() && !bad.exists(),
        "{rejected:?}"
    );
    let moved = format!("{}.corrupt-1800000000", grasp_journal::file_name(30));
    assert_eq!(rejected[0].moved_to.file_name().unwrap(), moved.as_str());
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn experts_open_without_their_training_state_and_load_back_whole() {
    let dir = tmpdir("released");
    let Opened { store, .. } = ModelStore::open(&dir, &HandLayout::icub(), NOW, None).unwrap();
    let book = expert("book");
    store.save(&book).unwrap();
    drop(store);
    let Opened { store, experts, .. } =
        ModelStore::open(&dir, &HandLayout::icub(), NOW, Some(Precision::F32)).unwrap();
    let [opened] = experts.as_slice() else {
        panic!("one expert, got {}", experts.len())
    };
    assert!(!opened.has_training_state());
    assert_eq!(opened.model().prediction_precision(), Precision::F32);
    let whole = store.load("book").unwrap();
    assert!(whole.has_training_state());
    assert_eq!(whole.to_bytes(), book.to_bytes());
    let mut opened = opened.clone();
    let mut at_f32 = whole.clone();
    at_f32.model_mut().set_prediction_precision(Precision::F32);
    opened.restore_training_state(at_f32).unwrap();
    assert_eq!(opened.to_bytes(), book.to_bytes());
    let err = store.load("lotion").unwrap_err().to_string();
    assert!(err.contains("lotion.expert"), "{err}");
    fs::remove_dir_all(&dir).unwrap();
}
