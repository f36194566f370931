//! TACO (thesis chapter 6): aligning demonstrations with task sketches and learning one
//! sub-policy per sub-task, and its baselines' aligners.
//!
//! - [`align`]: the alignment recursion, its posteriors (the exact gradients), decoding.
//! - [`train`]: TACO training, and behavioural cloning on fixed segmentations (GT-BC, CTC-BC).
//! - [`ctc`]: CTC-BC's gapless CTC aligner (MLP or bidirectional GRU).
//! - [`boundaries`]: decoded sub-task boundaries scored against ground truth (STOP precision
//!   and recall within a tolerance).

pub(crate) mod align;
pub(crate) mod boundaries;
#[cfg(feature = "nn")]
pub(crate) mod ctc;
#[cfg(feature = "nn")]
pub(crate) mod train;
pub use align::path_posteriors;
pub use boundaries::{boundaries, matched_boundaries, BoundaryCounts};
pub use ctc::{train_ctc, Ctc, CtcConfig};
pub use train::{align_demos, log_likelihoods, train, train_on_paths, Decode, Demo, Segmentation, TacoConfig};
