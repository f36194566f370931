//! Simulated worlds for the benchmarks (benchmarks.md). Pure: no files, no clocks, no global
//! state; every random draw comes from a seeded stream the caller owns, so a world rolled out
//! twice from the same seed gives the same numbers bit for bit.
//!
//! [`synth`] is the one part that writes: a world's expert demonstrations as real recordings,
//! through `lfdpipe-formats`' writers. Must never depend on Arrow, the tables or the pipeline.

pub mod factory;
pub mod gridworld;
pub mod navworld;
pub mod social;
pub mod socialnav;
pub mod synth;
pub mod tabular;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random stream of episode `episode` of a run seeded with `seed`: one ChaCha stream per
/// episode, so episode k is the same whatever the number of episodes generated with it, and
/// episodes can be generated in any order or in parallel.
pub fn episode_rng(seed: u64, episode: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(episode);
    rng
}
