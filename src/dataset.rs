//! The iCub grasp dataset's text format (Soh, Su, Demiris 2012): a parser from file text to
//! time slices, and the grouping of grasps by class. Reading the files is the caller's job.
//!
//! A file is `-10000` on its first line, then 7 lines per time slice: 9 encoder values; 5
//! per-finger maxima (derivable, ignored); 12 raw taxels for each of thumb, index, middle, ring,
//! little.

use crate::tactile::{
    HandLayout, HandProfile, IcubSelection, NotIcub, RawSlice, ICUB_FINGERS, ICUB_JOINTS,
    ICUB_TAXELS,
};
use thiserror::Error;

/// Lines per time slice in a dataset file.
pub const LINES_PER_SLICE: usize = 7;
/// Classes the dataset's authors flag as unreliable: not part of the 10 classes.
pub const UNRELIABLE_CLASSES: [&str; 1] = ["full_coke"];

/// A dataset file that does not follow the format.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DatasetError {
    /// The first line is not the `-10000` marker.
    #[error("{file}:1: the first line must be -10000, found {found:?}")]
    Header {
        /// File name.
        file: String,
        /// What the first line held.
        found: String,
    },
    /// A value is not a finite number.
    #[error("{file}:{line}: value {field} is {text:?}, not a finite number")]
    Value {
        /// File name.
        file: String,
        /// Line number, 1-based.
        line: usize,
        /// Field number on the line, 1-based.
        field: usize,
        /// The text found.
        text: String,
    },
    /// A line has the wrong number of values.
    #[error("{file}:{line}: expected {expected} values ({what}), found {found}")]
    FieldCount {
        /// File name.
        file: String,
        /// Line number, 1-based.
        line: usize,
        /// What the line holds.
        what: &'static str,
        /// Values expected.
        expected: usize,
        /// Values found.
        found: usize,
    },
    /// The file ends inside a time slice.
    #[error(
        "{file}:{line}: the file ends inside a time slice ({found} of {LINES_PER_SLICE} lines)"
    )]
    Truncated {
        /// File name.
        file: String,
        /// Last line number.
        line: usize,
        /// Lines of the last slice present.
        found: usize,
    },
    /// The file holds no time slice.
    #[error("{file}: no time slice after the -10000 line")]
    Empty {
        /// File name.
        file: String,
    },
    /// A file name is not `<class>_<trial>.txt`.
    #[error("{file}: a dataset file is named <class>_<trial>.txt, e.g. book_3.txt")]
    Name {
        /// File name.
        file: String,
    },
}

/// A dataset directory that cannot be read.
#[derive(Debug, Error)]
pub enum ReadError {
    /// A file or the directory cannot be read.
    #[error("cannot read {}", path.display())]
    Io {
        /// The file or directory.
        path: std::path::PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A grasp file does not parse.
    #[error(transparent)]
    Parse(#[from] DatasetError),
    /// The directory holds no grasp file.
    #[error("{} holds no grasp file (<class>_<trial>.txt)", .0.display())]
    NoGrasps(std::path::PathBuf),
}

/// One recorded grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    /// Object class, e.g. `blue_bear`.
    pub class: String,
    /// Trial number from the file name.
    pub trial: u32,
    /// Time slices, 10 Hz.
    pub slices: Vec<RawSlice>,
}

/// Splits a file name `<class>_<trial>.txt` into class and trial.
pub fn parse_file_name(file: &str) -> Result<(String, u32), DatasetError> {
    let err = || DatasetError::Name {
        file: file.to_string(),
    };
    let stem = file.strip_suffix(".txt").ok_or_else(err)?;
    let (class, trial) = stem.rsplit_once('_').ok_or_else(err)?;
    let trial = trial.parse().map_err(|_| err())?;
    if class.is_empty() {
        return Err(err());
    }
    Ok((class.to_string(), trial))
}

/// Parses one grasp file's text; `file` names it in errors.
pub fn parse_grasp_text(file: &str, text: &str) -> Result<Vec<RawSlice>, DatasetError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    match lines.next() {
        Some((_, "-10000")) => {}
        other => {
            return Err(DatasetError::Header {
                file: file.to_string(),
                found: other.map(|(_, l)| l.to_string()).unwrap_or_default(),
            })
        }
    }
    let mut slices = Vec::new();
    let mut encoders = vec![0.0; ICUB_JOINTS.len()];
    let mut maxima = [0.0; ICUB_FINGERS.len()];
    let mut taxels = vec![vec![0.0; ICUB_TAXELS]; ICUB_FINGERS.len()];
    let mut k = 0;
    let mut last = 1;
    for (line, text) in lines {
        last = line;
        let (out, what): (&mut [f64], _) = match k {
            0 => (&mut encoders, "joint encoders"),
            1 => (&mut maxima, "per-finger maxima"),
            f => (&mut taxels[f - 2], "taxels of one finger"),
        };
        parse_values(file, line, text, what, out)?;
        k += 1;
        if k == LINES_PER_SLICE {
            slices.push(RawSlice {
                encoders: encoders.clone(),
                taxels: taxels.clone(),
            });
            k = 0;
        }
    }
    if k != 0 {
        return Err(DatasetError::Truncated {
            file: file.to_string(),
            line: last,
            found: k,
        });
    }
    if slices.is_empty() {
        return Err(DatasetError::Empty {
            file: file.to_string(),
        });
    }
    Ok(slices)
}

/// Parses one whitespace-separated line of exactly `out.len()` finite values into `out`.
fn parse_values(
    file: &str,
    line: usize,
    text: &str,
    what: &'static str,
    out: &mut [f64],
) -> Result<(), DatasetError> {
    let mut n = 0;
    for (i, tok) in text.split_whitespace().enumerate() {
        let v: f64 = tok
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| DatasetError::Value {
                file: file.to_string(),
                line,
                field: i + 1,
                text: tok.to_string(),
            })?;
        if let Some(slot) = out.get_mut(i) {
            *slot = v;
        }
        n += 1;
    }
    if n != out.len() {
        return Err(DatasetError::FieldCount {
            file: file.to_string(),
            line,
            what,
            expected: out.len(),
            found: n,
        });
    }
    Ok(())
}

/// Parses one file given its name (`<class>_<trial>.txt`) and text.
pub fn parse_grasp_file(file: &str, text: &str) -> Result<Grasp, DatasetError> {
    let (class, trial) = parse_file_name(file)?;
    Ok(Grasp {
        class,
        trial,
        slices: parse_grasp_text(file, text)?,
    })
}

/// Reads every `*.txt` grasp file of a directory (other files are ignored).
pub fn read_dir(dir: &std::path::Path) -> Result<Dataset, ReadError> {
    let io = |path: &std::path::Path| {
        let path = path.to_path_buf();
        move |source| ReadError::Io { path, source }
    };
    let mut grasps = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("txt") {
            continue;
        }
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        grasps.push(parse_grasp_file(name, &text)?);
    }
    if grasps.is_empty() {
        return Err(ReadError::NoGrasps(dir.to_path_buf()));
    }
    Ok(Dataset::new(grasps))
}

/// The grasps of a dataset, sorted by class, then trial.
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    grasps: Vec<Grasp>,
}

impl Dataset {
    /// A dataset from grasps (any order).
    pub fn new(mut grasps: Vec<Grasp>) -> Self {
        grasps.sort_by(|a, b| (&a.class, a.trial).cmp(&(&b.class, b.trial)));
        Self { grasps }
    }

    /// Every grasp, sorted by class then trial.
    pub fn grasps(&self) -> &[Grasp] {
        &self.grasps
    }

    /// The class names, sorted.
    pub fn classes(&self) -> Vec<String> {
        let mut c: Vec<String> = self.grasps.iter().map(|g| g.class.clone()).collect();
        c.dedup();
        c
    }

    /// Keeps the grasps whose class and trial pass `keep`.
    pub fn filter(self, mut keep: impl FnMut(&Grasp) -> bool) -> Self {
        Self {
            grasps: self.grasps.into_iter().filter(|g| keep(g)).collect(),
        }
    }

    /// The grasps as `hand` would have recorded them: the slices reduced to the profile's
    /// joints and fingertips (all iCub ones), e.g. a three-finger hand from the iCub's five.
    pub fn for_hand(self, hand: &HandProfile) -> Result<Self, NotIcub> {
        let selection = IcubSelection::new(hand)?;
        if hand.layout() == HandLayout::icub() {
            return Ok(self);
        }
        let grasps = self
            .grasps
            .into_iter()
            .map(|g| Grasp {
                slices: g.slices.iter().map(|s| selection.select(s)).collect(),
                ..g
            })
            .collect();
        Ok(Self { grasps })
    }

    /// The paper's 10 classes x 20 grasps: unreliable classes dropped, trials 1-`max_trial` kept.
    pub fn paper_selection(self, max_trial: u32) -> Self {
        self.filter(|g| !UNRELIABLE_CLASSES.contains(&g.class.as_str()) && g.trial <= max_trial)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SLICE: &str = "1 2 3 4 5 6 7 8 9\n1 1 1 1 1\n\
        240 240 240 240 240 240 240 240 240 240 240 240\n\
        241 241 241 241 241 241 241 241 241 241 241 241\n\
        242 242 242 242 242 242 242 242 242 242 242 242\n\
        243 243 243 243 243 243 243 243 243 243 243 243\n\
        244 244 244 244 244 244 244 244 244 244 244 244\n";

    #[test]
    fn parses_slices() {
        let text = format!("-10000\n{SLICE}{SLICE}");
        let s = parse_grasp_text("x_1.txt", &text).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[1].encoders[8], 9.0);
        assert_eq!(s[0].taxels[4][11], 244.0);
    }

    #[test]
    fn errors_name_file_and_line() {
        let bad = format!("-10000\n{}", SLICE.replacen("241 241", "241 x", 1));
        let e = parse_grasp_text("book_2.txt", &bad)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "book_2.txt:5: value 2 is \"x\", not a finite number");
        let short = format!("-10000\n{}", SLICE.replacen("1 1 1 1 1", "1 1 1 1", 1));
        let e = parse_grasp_text("a_1.txt", &short).unwrap_err().to_string();
        assert!(e.starts_with("a_1.txt:3: expected 5 values"), "{e}");
        let cut: String = format!("-10000\n{SLICE}")
            .lines()
            .take(5)
            .collect::<Vec<_>>()
            .join("\n");
        let e = parse_grasp_text("a_1.txt", &cut).unwrap_err().to_string();
        assert!(
            e.contains("a_1.txt:5: the file ends inside a time slice (4 of 7"),
            "{e}"
        );
        let e = parse_grasp_text("a_1.txt", "12\n").unwrap_err().to_string();
        assert!(
            e.contains("a_1.txt:1: the first line must be -10000"),
            "{e}"
        );
        let nan = format!("-10000\n{}", SLICE.replacen("1 2 3", "1 NaN 3", 1));
        assert!(parse_grasp_text("a_1.txt", &nan).is_err());
        assert!(matches!(
            parse_grasp_text("a_1.txt", "-10000\n"),
            Err(DatasetError::Empty { .. })
        ));
    }

    #[test]
    fn file_names() {
        assert_eq!(
            parse_file_name("empty_vitamin_water_12.txt").unwrap(),
            ("empty_vitamin_water".into(), 12)
        );
        assert!(parse_file_name("book.txt").is_err());
        assert!(parse_file_name("book_1.csv").is_err());
        assert!(parse_file_name("_1.txt").is_err());
    }
}
