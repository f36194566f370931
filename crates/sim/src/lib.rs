//! Simulated worlds for the benchmarks (benchmarks.md). Pure: no files, no clocks, no global
//! state; every random draw comes from a seeded stream the caller owns, so a world rolled out
//! twice from the same seed gives the same numbers bit for bit.
//!
//! [`synth`] is the one part that writes: a world's expert demonstrations as real recordings,
//! through `lfdpipe-formats`' writers. Must never depend on Arrow, the tables or the pipeline.
//!
//! The API is one namespace per benchmark world ([`navworld`], [`socialnav`], [`tabular`],
//! [`gridworld`], [`factory`], [`social`]) and one per world's recordings under [`synth`]: each
//! world has its own `Config`, `Scenario` and topics, so the names stay short inside their world;
//! parts within a world are private behind its `pub use` list.
//!
//! Errors are a [`SimError`], whose variant says what went wrong (an option out of range, a
//! world that cannot be built, a recording that could not be written, an algorithm's
//! [`AlgoError`](lfdpipe_algo::AlgoError)).

mod error;
pub mod factory;
pub mod gridworld;
pub mod navworld;
pub mod social;
pub mod socialnav;
pub mod synth;
pub mod tabular;

pub use error::SimError;

/// Results of the worlds and of synth.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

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
