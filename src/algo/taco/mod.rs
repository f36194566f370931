//! TACO (thesis chapter 6): temporal alignment of demonstrations with task sketches. The
//! alignment objective and its exact gradients live in [`align`], independent of how the
//! sub-policies are parameterised.

pub mod align;
pub mod train;
