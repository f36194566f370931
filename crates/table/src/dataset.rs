//! A trajectory dataset as `lfdpipe ingest --map` writes it: a directory holding
//! `frames.parquet` and `episodes.parquet`, opened once, with each episode's rows found and
//! checked against the frames. The stages that learn from a dataset start here and turn it
//! into their algorithm's inputs.

use crate::{read_episodes, Episode, Frames, TableError};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Frames and episodes of one dataset directory.
pub struct Dataset {
    pub frames_path: PathBuf,
    pub episodes_path: PathBuf,
    pub frames: Frames,
    pub episodes: Vec<Episode>,
}

impl Dataset {
    /// Opens the dataset in `dir` — ours, or a LeRobot v3 dataset (its meta/info.json);
    /// a missing table is named with what the dep should be.
    pub fn open(dir: &Path) -> Result<Dataset, TableError> {
        if crate::lerobot::is_lerobot_dir(dir) {
            let (frames, episodes) = crate::lerobot::read::read(dir)?;
            return Ok(Dataset {
                frames_path: dir.join("data"),
                episodes_path: dir.join(crate::lerobot::EPISODES_DIR),
                frames,
                episodes,
            });
        }
        if dir.is_file() {
            return Err(TableError::Invalid {
                path: dir.to_path_buf(),
                message: "is a file; give the dataset's directory (the one holding frames.parquet and episodes.parquet, or a LeRobot v3 dataset)".into(),
            });
        }
        let frames_path = dir.join("frames.parquet");
        let episodes_path = dir.join("episodes.parquet");
        for p in [&frames_path, &episodes_path] {
            if !p.is_file() {
                return Err(TableError::Invalid {
                    path: p.clone(),
                    message:
                        "not found; the dep must be a trajectory dataset directory (what `lfdpipe ingest --map` writes, or a LeRobot v3 dataset)"
                            .into(),
                });
            }
        }
        let frames = Frames::read(&frames_path)?;
        let episodes = read_episodes(&episodes_path)?;
        Ok(Dataset {
            frames_path,
            episodes_path,
            frames,
            episodes,
        })
    }

    /// The rows of `frames` that hold episode `ep`: its `dataset_from_index..dataset_to_index`,
    /// refused unless every row in it carries the episode's index (two tables not written
    /// together would otherwise mix episodes silently).
    pub fn frames_of(&self, ep: &Episode) -> Result<Range<usize>, TableError> {
        let (from, to) = (ep.dataset_from_index, ep.dataset_to_index);
        let rows = usize::try_from(from).ok().zip(usize::try_from(to).ok());
        match rows {
            Some((f, t))
                if f < t
                    && t <= self.frames.len()
                    && self.frames.episode_index[f..t].iter().all(|&e| e == ep.episode_index) =>
            {
                Ok(f..t)
            }
            _ => Err(TableError::EpisodeFrames {
                path: self.episodes_path.clone(),
                episode: ep.episode_index,
                from,
                to,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{write_episodes, Label};

    fn episode(index: i64, from: i64, to: i64) -> Episode {
        Episode {
            episode_index: index,
            source: "rec.mcap".into(),
            source_blake3: String::new(),
            label: Label::Success,
            sketch: Vec::new(),
            length: to - from,
            dataset_from_index: from,
            dataset_to_index: to,
            t_start_ns: 0,
            t_end_ns: 0,
        }
    }

    #[test]
    fn a_missing_table_is_named_with_what_the_dep_should_be() {
        let dir = tempfile::tempdir().unwrap();
        let err = Dataset::open(dir.path()).err().unwrap().to_string();
        assert!(
            err.contains("frames.parquet: not found; the dep must be a trajectory dataset directory"),
            "{err}"
        );
        write_episodes(&dir.path().join("episodes.parquet"), &[episode(0, 0, 1)]).unwrap();
        let err = Dataset::open(dir.path()).err().unwrap().to_string();
        assert!(err.contains("frames.parquet: not found"), "{err}");
    }
}
