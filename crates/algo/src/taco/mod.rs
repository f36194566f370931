//! TACO (thesis chapter 6): aligning demonstrations with task sketches and learning one
//! sub-policy per sub-task, and its baselines' aligners.
//!
//! - [`align`]: the alignment recursion, its posteriors (the exact gradients), decoding.
//! - [`train`]: TACO training, and behavioural cloning on fixed segmentations (GT-BC, CTC-BC).
//! - [`ctc`]: CTC-BC's gapless CTC aligner (MLP or bidirectional GRU).

pub(crate) mod align;
#[cfg(feature = "nn")]
pub(crate) mod ctc;
#[cfg(feature = "nn")]
pub(crate) mod train;
pub use align::path_posteriors;
pub use ctc::{train_ctc, Ctc, CtcConfig};
pub use train::{align_demos, train, train_on_paths, Decode, Demo, Segmentation, TacoConfig};
