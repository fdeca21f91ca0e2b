//! One finished episode, one line of `episodes.jsonl`, and the reader of
//! those lines: line by line, so that neither the store that resumes a sweep
//! nor the Parquet writer holds the file, whatever its length.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::plan::Episode;
use crate::SweepError;

/// One finished episode, one line of `episodes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The episode: id, case, controller, its parameters and overrides.
    #[serde(flatten)]
    pub episode: Episode,
    /// Its `servo run --json` summary (`servo.run/8`); `None` when its scenario was refused.
    pub summary: Option<serde_json::Value>,
    /// Why its scenario was refused (a sampled value out of range, gains the check refuses).
    pub error: Option<String>,
}

/// The finished episodes of the `episodes.jsonl` of a sweep of `episodes`
/// episodes, in file order, read one line at a time; a torn last line (a
/// kill mid-write) is skipped, and an id outside the sweep is an error naming
/// the line.
pub fn records(path: &Path, episodes: u64) -> Result<Records, SweepError> {
    let file = File::open(path).map_err(|e| SweepError::io(path, e))?;
    Ok(Records {
        path: path.to_path_buf(),
        episodes,
        reader: BufReader::new(file),
        line: Vec::new(),
        number: 0,
    })
}

/// The iterator of [`records`].
pub struct Records {
    path: PathBuf,
    episodes: u64,
    reader: BufReader<File>,
    line: Vec<u8>,
    number: usize,
}

impl Iterator for Records {
    type Item = Result<Record, SweepError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.line.clear();
            match self.reader.read_until(b'\n', &mut self.line) {
                Err(e) => return Some(Err(SweepError::io(&self.path, e))),
                // The end, or a last line without its newline: torn.
                Ok(_) if self.line.last() != Some(&b'\n') => return None,
                Ok(_) => {}
            }
            self.number += 1;
            if self.line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let format = |message: String| SweepError::Format {
                path: self.path.clone(),
                message: format!("line {}: {message}", self.number),
            };
            let record = serde_json::from_slice::<Record>(&self.line)
                .map_err(|e| format(e.to_string()))
                .and_then(|record| {
                    if record.episode.id < self.episodes {
                        Ok(record)
                    } else {
                        Err(format(format!(
                            "episode {} is not in this sweep (its ids are 0 ..= {}); \
                             the line belongs to another sweep: move it out",
                            record.episode.id,
                            self.episodes.saturating_sub(1)
                        )))
                    }
                });
            return Some(record);
        }
    }
}
