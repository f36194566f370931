//! `synth`: simulated expert demonstrations written as real recordings, one per episode, plus
//! the map file that turns them into trajectories (`lfdpipe ingest DIR/* --map DIR/map.toml`).
//!
//! A [`World`] turns (seed, episode) into timed messages and knows its map file; the recording
//! writers ([`lfdpipe_formats::create_writer`]) turn messages into files. Adding a world: one module here and one
//! line in [`worlds`].

pub mod navworld;
pub mod social;
pub mod socialnav;
pub mod tabular;

use crate::{Result, SimError};
use lfdpipe_formats::{RecordError, Value, WriteFormat as Format, Written};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A topic of a world's recordings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicDecl {
    pub topic: &'static str,
    /// `pkg/Type`, one of the types the writers bundle.
    pub type_name: &'static str,
}

/// One message: which topic (index into [`Episode::topics`]), when, what.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped {
    pub topic: usize,
    pub time_ns: i64,
    pub msg: Value,
}

/// One episode as a recording holds it: topics, then messages in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub topics: Vec<TopicDecl>,
    pub messages: Vec<Stamped>,
}

/// A simulated world that can write demonstrations.
pub trait World: Sync {
    /// What `lfdpipe synth WORLD` calls it.
    fn name(&self) -> &'static str;
    /// One line for `lfdpipe synth --list`.
    fn summary(&self) -> &'static str;
    /// Episode `episode` of a run seeded with `seed`; the same whatever the number of episodes.
    fn episode(&self, seed: u64, episode: u64) -> Episode;
    /// The text of `map.toml`: how `ingest --map` turns these recordings into trajectories.
    fn map_toml(&self) -> String;
}

/// Every world, in the order `--list` shows them.
pub fn worlds() -> Vec<&'static dyn World> {
    vec![
        &navworld::NavWorldSynth,
        &tabular::GRID_CONTRASTING,
        &tabular::GRID_OVERLAPPING,
        &tabular::GRID_COMPLEMENTARY,
        &tabular::FACTORY,
        &socialnav::HOLONOMIC_UNKNOWN_WEIGHTS,
        &socialnav::HOLONOMIC_UNKNOWN_FEATURES,
        &socialnav::UNICYCLE_UNKNOWN_WEIGHTS,
        &socialnav::UNICYCLE_UNKNOWN_FEATURES,
        &social::SocialGroupSynth,
        &social::SocialFollowSynth,
    ]
}

/// The world called `name`, or an error that lists the worlds.
pub fn world(name: &str) -> Result<&'static dyn World> {
    worlds().into_iter().find(|w| w.name() == name).ok_or_else(|| {
        let names: Vec<&str> = worlds().iter().map(|w| w.name()).collect();
        SimError::config(format!("unknown world `{name}`; the worlds are {}", names.join(", ")))
    })
}

/// At most this many episodes per run: episode k starts k·1000 s after 2026-01-01, and ROS
/// times end in 2038.
pub const MAX_EPISODES: u64 = 100_000;

/// What to synthesize.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub world: String,
    pub episodes: u64,
    pub seed: u64,
    pub format: Format,
}

/// What a run wrote.
#[derive(Debug, Clone)]
pub struct SynthSummary {
    pub world: String,
    pub format: Format,
    pub episodes: u64,
    /// The recordings, in episode order.
    pub recordings: Vec<PathBuf>,
    pub map: PathBuf,
    pub messages: u64,
    /// Bytes on disk of the recordings and the map.
    pub bytes: u64,
    pub seconds: f64,
}

/// Checks the options before anything is written; errors name the option and what it takes.
pub fn check(opts: &SynthOptions) -> Result<&'static dyn World> {
    let w = world(&opts.world)?;
    if opts.episodes == 0 || opts.episodes > MAX_EPISODES {
        return Err(SimError::config(format!(
            "episodes must be from 1 to {MAX_EPISODES}; got {}",
            opts.episodes
        )));
    }
    Ok(w)
}

/// The recording stem of episode `k`: `navworld_0000`.
pub fn stem(world: &str, k: u64) -> String {
    format!("{world}_{k:04}")
}

/// Whether `name` is how [`stem`] and [`Format::output_name`] name some recording of `world`.
fn is_recording_name(world: &str, name: &str) -> bool {
    let Some(rest) = name.strip_prefix(world).and_then(|r| r.strip_prefix('_')) else {
        return false;
    };
    let digits = rest
        .strip_suffix(".mcap")
        .or_else(|| rest.strip_suffix(".bag"))
        .unwrap_or(rest);
    digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit())
}

/// Recordings of an earlier run in `dir` that this run would not overwrite: left there, a glob
/// like `DIR/*.mcap` would mix them in, so we stop instead of guessing.
fn stale(dir: &Path, world: &str, keep: &HashSet<String>) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<String> = rd
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_recording_name(world, n) && !keep.contains(n))
        .collect();
    v.sort();
    v
}

/// Writes `opts.episodes` recordings and `map.toml` into `out`; `progress(done, total)` is
/// called after each episode.
pub fn synthesize(opts: &SynthOptions, out: &Path, progress: &dyn Fn(u64, u64)) -> Result<SynthSummary> {
    let started = Instant::now();
    let w = check(opts)?;
    let names: HashSet<String> = (0..opts.episodes)
        .map(|k| opts.format.output_name(&stem(w.name(), k)))
        .collect();
    let old = stale(out, w.name(), &names);
    if !old.is_empty() {
        return Err(SimError::StaleRecordings {
            dir: out.to_path_buf(),
            stale: old,
        });
    }
    std::fs::create_dir_all(out).map_err(|source| SimError::Io {
        doing: "create",
        path: out.to_path_buf(),
        source,
    })?;
    let mut recordings = Vec::new();
    let (mut messages, mut bytes) = (0, 0);
    for k in 0..opts.episodes {
        let episode = w.episode(opts.seed, k);
        let written = write_episode(&episode, opts.format, out, &stem(w.name(), k))?;
        messages += written.messages;
        bytes += written.bytes;
        recordings.push(written.path);
        progress(k + 1, opts.episodes);
    }
    let map = out.join("map.toml");
    let text = w.map_toml();
    lfdpipe_fsx::write_atomic(&map, text.as_bytes()).map_err(|source| SimError::Io {
        doing: "write",
        path: map.clone(),
        source,
    })?;
    bytes += text.len() as u64;
    Ok(SynthSummary {
        world: w.name().to_string(),
        format: opts.format,
        episodes: opts.episodes,
        recordings,
        map,
        messages,
        bytes,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// One episode → one recording named `stem` in `dir`.
pub fn write_episode(episode: &Episode, format: Format, dir: &Path, stem: &str) -> Result<Written, RecordError> {
    let mut w = lfdpipe_formats::create_writer(format, dir, stem)?;
    let ids = episode
        .topics
        .iter()
        .map(|t| w.add_topic(t.topic, t.type_name))
        .collect::<Result<Vec<u32>, _>>()?;
    for m in &episode.messages {
        let id = ids.get(m.topic).ok_or_else(|| {
            RecordError::at(
                &dir.join(stem),
                format!("a message names topic {}, which the world did not declare", m.topic),
            )
        })?;
        w.write(*id, m.time_ns, &m.msg)?;
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_names_are_recognised_exactly() {
        assert!(is_recording_name("navworld", "navworld_0000.mcap"));
        assert!(is_recording_name("navworld", "navworld_0012"));
        assert!(is_recording_name("navworld", "navworld_12345.bag"));
        assert!(!is_recording_name("navworld", "navworld_12.bag"));
        assert!(!is_recording_name("navworld", "map.toml"));
        assert!(!is_recording_name("navworld", "navworld_0000.txt"));
    }

    #[test]
    fn bad_options_name_the_option_and_the_choices() {
        let opts = |world: &str, episodes| SynthOptions {
            world: world.into(),
            episodes,
            seed: 0,
            format: Format::Mcap,
        };
        assert!(check(&opts("nope", 1)).err().unwrap().to_string().contains("navworld"));
        assert!(check(&opts("navworld", 0))
            .err()
            .unwrap()
            .to_string()
            .contains("episodes"));
        assert!(matches!(check(&opts("nope", 1)), Err(SimError::Config(_))));
        assert!(check(&opts("navworld", 1)).is_ok());
    }
}
