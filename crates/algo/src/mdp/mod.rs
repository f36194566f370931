//! Finite MDPs and the maximum causal entropy machinery on them (thesis §2, §3.1).

mod blocks;
mod demos;
mod forward;
mod model;
mod soft;
mod softmax;
#[cfg(test)]
mod tests;

pub use demos::{empirical_feature_expectations, initial_distribution, sample_trajectory};
pub use forward::{model_feature_expectations, model_feature_expectations_many, visitation};
pub use model::{Features, Mdp, Transition};
pub use soft::{soft_value_iteration, soft_value_iteration_into, SoftPolicy};
