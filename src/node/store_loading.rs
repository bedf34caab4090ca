//! Reading expert files for [`super::ModelStore`]: each checked and decoded (and, for a node,
//! its training state released) on as many threads as there are cores.

use crate::classifier::Expert;
use crate::gp::Precision;
use crate::model_file::{decode, decode_for_prediction, file_name, label_of, ModelFileError};
use crate::tactile::HandLayout;
use std::fs;
use std::path::{Path, PathBuf};

/// What reading one expert file gave.
pub(super) enum Loaded {
    Expert(Box<Expert>),
    /// Of another hand: the directory is refused.
    OtherHand(String),
    /// Damaged, or not the file of the class it holds: moved aside.
    Refused(String),
}

/// Reads, checks and decodes one expert file of `hand`; with `released`, at that precision and
/// without its training state.
pub(super) fn load_expert(path: &Path, hand: &HandLayout, released: Option<Precision>) -> Loaded {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let read = match released {
        // The head and prediction sections only.
        Some(Precision::F32) => fs::File::open(path).and_then(|mut f| {
            let len = f.metadata()?.len();
            Ok(decode_for_prediction(&mut f, len, hand))
        }),
        _ => fs::read(path).map(|b| decode(&b, hand)),
    };
    match read {
        Err(e) => Loaded::Refused(e.to_string()),
        Ok(Err(e @ ModelFileError::Hand { .. })) => Loaded::OtherHand(e.to_string()),
        Ok(Err(e)) => Loaded::Refused(e.to_string()),
        Ok(Ok(e)) => match label_of(name) {
            Some(l) if l == e.name() && file_name(&l) == name => {
                let mut e = Box::new(e);
                if let Some(precision) = released.filter(|_| e.has_training_state()) {
                    e.model_mut().set_prediction_precision(precision);
                    e.release_training_state();
                }
                Loaded::Expert(e)
            }
            _ => Loaded::Refused(format!(
                "holds class {:?}, whose file would be {}",
                e.name(),
                file_name(e.name())
            )),
        },
    }
}

/// [`load_expert`] for every path, in order, on as many threads as there are cores (each file's
/// checksum is checked and its model decoded, and its predictor built, before it is used).
pub(super) fn load_experts(
    paths: &[PathBuf],
    hand: &HandLayout,
    released: Option<Precision>,
) -> Vec<Loaded> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = cores.min(paths.len()).max(1);
    if threads == 1 {
        return paths
            .iter()
            .map(|p| load_expert(p, hand, released))
            .collect();
    }
    let mut loaded: Vec<Option<Loaded>> = (0..paths.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|w| {
                s.spawn(move || {
                    let mine = paths.iter().enumerate().skip(w).step_by(threads);
                    mine.map(|(i, p)| (i, load_expert(p, hand, released)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for worker in workers {
            // A panic while decoding is the decoder's bug, not a damaged file: it propagates.
            for (i, l) in worker.join().expect("an expert file's decoder panicked") {
                loaded[i] = Some(l);
            }
        }
    });
    loaded
        .into_iter()
        .map(|l| l.expect("every file loaded"))
        .collect()
}
