//! What people look at: figures of learning curves and results.

pub mod costmap;
pub mod figure;
pub mod heatmap;
pub mod plot;
pub mod scatter;
pub mod ticks;
