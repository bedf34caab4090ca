//! Where the node's experts persist: [`ExpertStore`], and the model directory that implements
//! it, one checksummed file per class ([`crate::model_file`]), written atomically (temporary
//! file, fsync, rename, fsync of the directory) so that a crash or kill never leaves a
//! half-written expert where a good one was. The finished grasps waiting for a label are
//! journalled the same way in its `grasps/` folder, one file per grasp
//! ([`crate::grasp_journal`]). Expert and grasp files both record the hand profile's layout
//! they were made with. Files that do not load are reported and moved aside; the others load.
//! A directory holding experts or grasps of another hand profile than the configured one
//! (experts only, grasps only, or both) is refused whole, naming both profiles, and nothing in
//! it is touched.

use crate::classifier::Expert;
use crate::fleet::{self, FleetRecord, RecordId};
use crate::gp::Precision;
use crate::grasp_journal::{self, JournalEntry, JournalError};
use crate::model_file::{encode, file_name, EXTENSION};
use crate::tactile::HandLayout;
use loading::{load_experts, Loaded};
use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A model directory that cannot be used.
#[derive(Debug, Error)]
pub enum StoreError {
    /// A file operation failed.
    #[error("cannot {what} {}", path.display())]
    Io {
        /// What was attempted, e.g. `write`.
        what: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// Another process holds the directory's lock.
    #[error(
        "the model directory {} is in use by another stork process ({} is locked): \
         give each node its own --model-dir",
        dir.display(),
        lock.display()
    )]
    Locked {
        /// The directory.
        dir: PathBuf,
        /// Its lock file.
        lock: PathBuf,
    },
    /// An expert's file, read back for its training state, does not load or does not hold the
    /// expert in memory.
    #[error("{}: {reason}", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file learned or journalled under another hand profile.
    #[error(
        "{}: {reason}; give this hand its own model directory, or configure the hand the \
         directory was learned with",
        path.display()
    )]
    OtherHand {
        /// The file.
        path: PathBuf,
        /// Both hands.
        reason: String,
    },
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> StoreError {
    let path = path.to_path_buf();
    move |source| StoreError::Io { what, path, source }
}

/// How the writes to a store went: each failed write (of an expert or a journalled grasp, a
/// removal) is counted and kept as the store's failure until a later write succeeds.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StoreHealth {
    failures: u64,
    failing: Option<String>,
}

impl StoreHealth {
    /// Notes the outcome of one write and hands it on.
    pub fn note<T>(&mut self, result: Result<T, StoreError>) -> Result<T, StoreError> {
        match &result {
            Ok(_) => self.failing = None,
            Err(e) => {
                self.failures += 1;
                self.failing = Some(super::error_chain(e));
            }
        }
        result
    }

    /// Writes that failed so far.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// The error of the latest write, when it failed (`None` once a write succeeds again).
    pub fn failing(&self) -> Option<&str> {
        self.failing.as_deref()
    }
}

/// Where experts are saved durably: when `save` or `remove` returns `Ok`, the change survives a
/// crash.
pub trait ExpertStore {
    /// Durably writes an expert (one that holds its training state).
    fn save(&self, expert: &Expert) -> Result<(), StoreError>;
    /// The expert of `label` as last saved, whole (with its training state).
    fn load(&self, label: &str) -> Result<Expert, StoreError>;
    /// Whether what it saves can be loaded back: then an expert saved may give up its training
    /// state until it learns again ([`Expert::release_training_state`]).
    fn keeps_experts(&self) -> bool {
        true
    }
    /// Durably removes a class's expert (absent is fine).
    fn remove(&self, label: &str) -> Result<(), StoreError>;
    /// Durably writes a finished grasp of the journal (replacing the one of the same `seq`).
    fn journal(&self, entry: &JournalEntry) -> Result<(), StoreError>;
    /// Durably removes the journal's grasp `seq` (absent is fine).
    fn unjournal(&self, seq: u64) -> Result<(), StoreError>;
    /// Durably writes a fleet record (replacing one of the same id).
    fn keep_record(&self, record: &FleetRecord) -> Result<(), StoreError>;
    /// Durably removes a fleet record (absent is fine).
    fn drop_record(&self, id: &RecordId) -> Result<(), StoreError>;
    /// Durably writes which fleet teachings each class's saved expert learned (class →
    /// [`fleet::digest`]).
    fn save_learned(&self, learned: &BTreeMap<String, u64>) -> Result<(), StoreError>;
    /// Where the experts are, for reports.
    fn location(&self) -> String;
}

/// A store that keeps nothing: a node's core run where nothing must outlive the run (`stork
/// replay`), every save and journal write accepted and dropped.
#[derive(Clone, Copy, Debug, Default)]
pub struct Discard;

impl ExpertStore for Discard {
    fn save(&self, _: &Expert) -> Result<(), StoreError> {
        Ok(())
    }
    fn load(&self, label: &str) -> Result<Expert, StoreError> {
        Err(StoreError::Unreadable {
            path: PathBuf::from(label),
            reason: "nothing is kept".to_string(),
        })
    }
    fn keeps_experts(&self) -> bool {
        false
    }
    fn remove(&self, _: &str) -> Result<(), StoreError> {
        Ok(())
    }
    fn journal(&self, _: &JournalEntry) -> Result<(), StoreError> {
        Ok(())
    }
    fn unjournal(&self, _: u64) -> Result<(), StoreError> {
        Ok(())
    }
    fn keep_record(&self, _: &FleetRecord) -> Result<(), StoreError> {
        Ok(())
    }
    fn drop_record(&self, _: &RecordId) -> Result<(), StoreError> {
        Ok(())
    }
    fn save_learned(&self, _: &BTreeMap<String, u64>) -> Result<(), StoreError> {
        Ok(())
    }
    fn location(&self) -> String {
        "nowhere (nothing is kept)".to_string()
    }
}

/// The default model directory: `$XDG_DATA_HOME/stork/models`, else
/// `$HOME/.local/share/stork/models`, else `./stork-models`.
pub fn default_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("XDG_DATA_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("stork/models");
    }
    match std::env::var_os("HOME").filter(|h| !h.is_empty()) {
        Some(h) => PathBuf::from(h).join(".local/share/stork/models"),
        None => PathBuf::from("stork-models"),
    }
}

/// A file that did not load, and where it went.
#[derive(Debug)]
pub struct Rejected {
    /// The file as found.
    pub path: PathBuf,
    /// Why it did not load.
    pub reason: String,
    /// Where it was moved.
    pub moved_to: PathBuf,
}

/// A model directory, locked for this process (`.lock`, an advisory file lock) so that two
/// nodes never write the same experts.
pub struct ModelStore {
    dir: PathBuf,
    hand: HandLayout,
    _lock: File,
}

fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io("sync the model directory", dir))
}

/// What opening a model directory gives.
pub struct Opened {
    /// The store.
    pub store: ModelStore,
    /// The experts that load.
    pub experts: Vec<Expert>,
    /// The journal's finished grasps that load, oldest first.
    pub grasps: Vec<JournalEntry>,
    /// The files that did not load (moved aside).
    pub rejected: Vec<Rejected>,
}

/// The folder of the grasp journal in a model directory.
const GRASPS_DIR: &str = "grasps";
/// The folder of the fleet's records in a model directory.
const RECORDS_DIR: &str = "fleet/records";
/// The file of which fleet teachings each saved expert learned.
const LEARNED_FILE: &str = "fleet/learned";

/// What opening a model directory's fleet records gives.
pub struct FleetOpened {
    /// The records that load.
    pub records: Vec<FleetRecord>,
    /// Which teachings each class's saved expert learned (empty when the file is absent or
    /// does not load: every class is then learned again from its records).
    pub learned: BTreeMap<String, u64>,
    /// The files that did not load (moved aside).
    pub rejected: Vec<Rejected>,
}

/// Moves a file that does not load aside as `<name>.corrupt-<unix seconds>`, stamped `now`
/// (seconds since the epoch).
fn move_aside(path: &Path, reason: String, now: f64) -> Result<Rejected, StoreError> {
    let stamp = now.max(0.0) as u64;
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let moved_to = path.with_file_name(format!("{name}.corrupt-{stamp}"));
    fs::rename(path, &moved_to).map_err(io("move aside the bad file", path))?;
    Ok(Rejected {
        path: path.to_path_buf(),
        reason,
        moved_to,
    })
}

/// Creates `dir` if needed, durably (its entry in its parent synced).
fn create_dir(dir: &Path) -> Result<(), StoreError> {
    if dir.is_dir() {
        return Ok(());
    }
    fs::create_dir_all(dir).map_err(io("create the directory", dir))?;
    sync_dir(dir)?;
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        sync_dir(parent)?;
    }
    Ok(())
}

/// The files of `dir`, sorted; leftover temporary files of an interrupted write removed.
fn listing(dir: &Path) -> Result<Vec<PathBuf>, StoreError> {
    let mut names: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(io("list the directory", dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let tmp = p
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(".tmp-"));
            if tmp {
                let _ = fs::remove_file(p);
            }
            !tmp
        })
        .collect();
    names.sort();
    Ok(names)
}

/// Durably writes `bytes` as `dir/name`: when this returns, the file is complete on disk.
fn write_durably(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, StoreError> {
    let target = dir.join(name);
    let tmp = dir.join(format!(".tmp-{}-{name}", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    if let Err(e) = write() {
        let _ = fs::remove_file(&tmp);
        return Err(io("write", &tmp)(e));
    }
    fs::rename(&tmp, &target).map_err(io("move into place", &target))?;
    sync_dir(dir)?;
    Ok(target)
}

/// Durably removes `path` (absent is fine).
fn remove_durably(path: &Path) -> Result<(), StoreError> {
    match fs::remove_file(path) {
        Ok(()) => sync_dir(path.parent().unwrap_or(Path::new("."))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io("remove", path)(e)),
    }
}

impl ModelStore {
    /// Opens (creating it if needed) a model directory of experts of `hand` and loads them.
    /// Leftover temporary files of an interrupted write are removed; files that do not load are
    /// moved aside as `<name>.corrupt-<now>` (`now` in seconds since the epoch) and returned.
    /// An expert or grasp of another hand is an error, before anything is moved. With
    /// `released`, each expert predicts at that precision and gives up its training state as it
    /// is loaded (a node's experts: [`ExpertStore::load`] reads it back to learn).
    pub fn open(
        dir: &Path,
        hand: &HandLayout,
        now: f64,
        released: Option<Precision>,
    ) -> Result<Opened, StoreError> {
        create_dir(dir)?;
        let lock_path = dir.join(".lock");
        let lock = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(io("open", &lock_path))?;
        if lock.try_lock().is_err() {
            return Err(StoreError::Locked {
                dir: dir.to_path_buf(),
                lock: lock_path,
            });
        }
        // Everything is read and checked first: a file of another hand refuses the directory
        // before any bad file is moved aside.
        let paths: Vec<PathBuf> = listing(dir)?
            .into_iter()
            .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(EXTENSION))
            .collect();
        let mut expert_files = Vec::with_capacity(paths.len());
        for (path, loaded) in paths.iter().zip(load_experts(&paths, hand, released)) {
            let loaded = match loaded {
                Loaded::OtherHand(reason) => {
                    let path = path.clone();
                    return Err(StoreError::OtherHand { path, reason });
                }
                Loaded::Refused(reason) => Err(reason),
                Loaded::Expert(e) => Ok(*e),
            };
            expert_files.push((path.clone(), loaded));
        }
        let grasps_dir = dir.join(GRASPS_DIR);
        create_dir(&grasps_dir)?;
        let mut grasp_files = Vec::new();
        for path in listing(&grasps_dir)? {
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            if path.extension().and_then(|e| e.to_str()) != Some(grasp_journal::EXTENSION) {
                continue;
            }
            let loaded = match fs::read(&path).map(|b| grasp_journal::decode(&b, hand)) {
                Err(e) => Err(e.to_string()),
                Ok(Err(e @ JournalError::Hand { .. })) => {
                    let reason = e.to_string();
                    return Err(StoreError::OtherHand { path, reason });
                }
                // A grasp file that records no hand is moved aside as a file that does not load.
                Ok(Err(e)) => Err(e.to_string()),
                Ok(Ok(g)) if grasp_journal::file_name(g.seq) == name => Ok(g),
                Ok(Ok(g)) => Err(format!(
                    "holds grasp {} of sequence {}, whose file would be {}",
                    g.id,
                    g.seq,
                    grasp_journal::file_name(g.seq)
                )),
            };
            grasp_files.push((path, loaded));
        }
        let (mut experts, mut grasps, mut rejected) = (Vec::new(), Vec::new(), Vec::new());
        for (path, loaded) in expert_files {
            match loaded {
                Ok(e) => experts.push(e),
                Err(reason) => rejected.push(move_aside(&path, reason, now)?),
            }
        }
        for (path, loaded) in grasp_files {
            match loaded {
                Ok(g) => grasps.push(g),
                Err(reason) => rejected.push(move_aside(&path, reason, now)?),
            }
        }
        grasps.sort_by_key(|g| g.seq);
        if !rejected.is_empty() {
            sync_dir(dir)?;
            sync_dir(&grasps_dir)?;
        }
        Ok(Opened {
            store: Self {
                dir: dir.to_path_buf(),
                hand: hand.clone(),
                _lock: lock,
            },
            experts,
            grasps,
            rejected,
        })
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Loads the fleet's records and the learned-state file (creating `fleet/records/` if
    /// needed). Files that do not load are moved aside as `<name>.corrupt-<now>`; a record of
    /// another hand is an error, before anything is moved.
    pub fn open_fleet(&self, now: f64) -> Result<FleetOpened, StoreError> {
        let dir = self.dir.join(RECORDS_DIR);
        create_dir(&dir)?;
        let mut files = Vec::new();
        for path in listing(&dir)? {
            if path.extension().and_then(|e| e.to_str()) != Some(fleet::file::EXTENSION) {
                continue;
            }
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default()
                .to_string();
            let loaded = match fs::read(&path).map(|b| fleet::file::decode(&b, &self.hand)) {
                Err(e) => Err(e.to_string()),
                Ok(Err(e @ fleet::file::RecordFileError::Hand { .. })) => {
                    let reason = e.to_string();
                    return Err(StoreError::OtherHand { path, reason });
                }
                Ok(Err(e)) => Err(e.to_string()),
                Ok(Ok(r)) if fleet::file::file_name(&r.id) == name => Ok(r),
                Ok(Ok(r)) => Err(format!(
                    "holds record {}, whose file would be {}",
                    fleet::id_text(&r.id),
                    fleet::file::file_name(&r.id)
                )),
            };
            files.push((path, loaded));
        }
        let (mut records, mut rejected) = (Vec::new(), Vec::new());
        for (path, loaded) in files {
            match loaded {
                Ok(r) => records.push(r),
                Err(reason) => rejected.push(move_aside(&path, reason, now)?),
            }
        }
        let learned_path = self.dir.join(LEARNED_FILE);
        let learned = match fs::read(&learned_path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => BTreeMap::new(),
            Err(e) => return Err(io("read", &learned_path)(e)),
            Ok(bytes) => match fleet::file::decode_learned(&bytes) {
                Ok(m) => m,
                Err(e) => {
                    rejected.push(move_aside(&learned_path, e.to_string(), now)?);
                    BTreeMap::new()
                }
            },
        };
        if !rejected.is_empty() {
            sync_dir(&dir)?;
        }
        Ok(FleetOpened {
            records,
            learned,
            rejected,
        })
    }

    /// Durably writes an expert: when this returns, the file is complete on disk.
    pub fn save_file(&self, expert: &Expert) -> Result<PathBuf, StoreError> {
        write_durably(
            &self.dir,
            &file_name(expert.name()),
            &encode(expert, &self.hand),
        )
    }
}

impl ExpertStore for ModelStore {
    fn save(&self, expert: &Expert) -> Result<(), StoreError> {
        self.save_file(expert).map(|_| ())
    }

    fn load(&self, label: &str) -> Result<Expert, StoreError> {
        let path = self.dir.join(file_name(label));
        match loading::load_expert(&path, &self.hand, None) {
            Loaded::Expert(e) => Ok(*e),
            Loaded::OtherHand(reason) | Loaded::Refused(reason) => {
                Err(StoreError::Unreadable { path, reason })
            }
        }
    }

    fn remove(&self, label: &str) -> Result<(), StoreError> {
        remove_durably(&self.dir.join(file_name(label)))
    }

    fn journal(&self, entry: &JournalEntry) -> Result<(), StoreError> {
        let dir = self.dir.join(GRASPS_DIR);
        let bytes = grasp_journal::encode(entry, &self.hand);
        write_durably(&dir, &grasp_journal::file_name(entry.seq), &bytes).map(|_| ())
    }

    fn unjournal(&self, seq: u64) -> Result<(), StoreError> {
        remove_durably(
            &self
                .dir
                .join(GRASPS_DIR)
                .join(grasp_journal::file_name(seq)),
        )
    }

    fn keep_record(&self, record: &FleetRecord) -> Result<(), StoreError> {
        let dir = self.dir.join(RECORDS_DIR);
        create_dir(&dir)?;
        let bytes = fleet::file::encode(record, &self.hand);
        write_durably(&dir, &fleet::file::file_name(&record.id), &bytes).map(|_| ())
    }

    fn drop_record(&self, id: &RecordId) -> Result<(), StoreError> {
        remove_durably(&self.dir.join(RECORDS_DIR).join(fleet::file::file_name(id)))
    }

    fn save_learned(&self, learned: &BTreeMap<String, u64>) -> Result<(), StoreError> {
        let path = self.dir.join(LEARNED_FILE);
        let dir = path.parent().expect("a file in a folder");
        create_dir(dir)?;
        let bytes = fleet::file::encode_learned(learned);
        write_durably(dir, "learned", &bytes).map(|_| ())
    }

    fn location(&self) -> String {
        self.dir.display().to_string()
    }
}

#[path = "store_loading.rs"]
mod loading;
#[cfg(test)]
#[path = "store_tests.rs"]
mod tests;
