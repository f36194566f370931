//! TACO (thesis chapter 6): aligning demonstrations with task sketches and learning one
//! sub-policy per sub-task, and its baselines' aligners.
//!
//! - [`align`]: the alignment recursion, its posteriors (the exact gradients), decoding.
//! - [`train`]: TACO training, and behavioural cloning on fixed segmentations (GT-BC, CTC-BC).
//! - [`ctc`]: CTC-BC's gapless CTC aligner (MLP or bidirectional GRU).

pub mod align;
#[cfg(feature = "nn")]
pub mod ctc;
#[cfg(feature = "nn")]
pub mod train;
