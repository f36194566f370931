//! The wall clock, for the stages that report how long learning took (the experiments and the
//! algorithms read no clock themselves: they are given one).

use std::time::Instant;

/// Seconds since this call, as the experiments' `Clock` reads them.
pub fn wall_seconds() -> impl Fn() -> f64 + Sync {
    let origin = Instant::now();
    move || origin.elapsed().as_secs_f64()
}
