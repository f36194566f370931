//! Neural sub-policies for TACO (thesis §6.4) on burn, pure: no files, no clocks.
//!
//! burn 0.22 tensors carry no backend type parameter: the backend is a property of the
//! [`Device`] a tensor lives on. [`cpu`] is the pure-Rust `flex` backend and [`cpu_autodiff`]
//! the same backend with gradients, which training uses; with the `cuda` feature, `cuda()`
//! gives an NVIDIA GPU. Tensors are f32.
//!
//! - [`mlp`]: a multilayer perceptron with configurable hidden sizes and ReLU/tanh.
//! - [`policy`]: a sub-policy with separate action and STOP networks and a batch API giving
//!   per-step log π(a|s), log P(STOP|s) and log P(continue|s).
//! - [`bc`]: behavioural cloning with Adam on weighted (state, action, STOP) rows.
//! - [`sequence`]: a per-step classifier over sequences (MLP or bidirectional GRU), CTC-BC's
//!   aligner.
//! - [`dbsoc`]: DBSoC (thesis §5.3), CNN + LSTM behavioural cloning of a social robot's
//!   (v, ω), and its LSTM-only and CONV-only ablations.
//! - [`store`]: trained networks to and from SafeTensors bytes.

pub mod bc;
pub mod dbsoc;
pub(crate) mod mlp;
pub(crate) mod policy;
pub(crate) mod sequence;
pub(crate) mod store;

pub use burn::tensor::Device;
pub use mlp::Nonlinearity;
pub use policy::{ActionSpace, SubPolicy, SubPolicyConfig};
pub use sequence::{Encoder, SequenceClassifierConfig};
pub use store::{load_policies, load_safetensors, to_safetensors, PolicySet};

/// Runs `f` (which seeds a device and draws from it: weight initialisation, dropout masks)
/// while no other seeded work runs in this process. burn's random stream is one per process,
/// not per device, so two trainings in parallel threads (tests, or pipeline stages run with
/// `--jobs 2`) would draw each other's numbers and neither would be reproducible from its seed.
/// Training on the CPU backend uses one core, so what this costs is parallelism between
/// trainings, not within one.
///
/// burn initialises parameters lazily: `init` only records how, and the numbers are drawn
/// where a parameter is first read. For a model that is trained, that is the first forward
/// pass inside the training's own `seeded` section (which re-seeds with the same seed); a
/// freshly initialised model run *outside* one (a forward pass on untrained weights) draws
/// unguarded, and could shift the stream of a training running beside it.
pub fn seeded<T>(device: &Device, seed: u64, f: impl FnOnce() -> T) -> T {
    static STREAM: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = STREAM.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    device.seed(seed);
    f()
}

/// The pure-Rust CPU backend (`flex`), without gradients: evaluation and rollouts.
pub fn cpu() -> Device {
    Device::flex()
}

/// The pure-Rust CPU backend with autodiff: training.
pub fn cpu_autodiff() -> Device {
    Device::flex().autodiff()
}

/// CUDA device `index` with autodiff (the `cuda` feature).
#[cfg(feature = "cuda")]
pub fn cuda(index: usize) -> Device {
    Device::cuda(index).autodiff()
}
