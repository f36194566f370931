//! `observation.people` from a people tracker's topic (the map's `[people]` section, README
//! "[people]"): per frame, the tracked people's range, bearing, their rates and the primary
//! flag, in the robot frame.
//!
//! - [`section`]: the `[people]` section of the map file, checked;
//! - [`geometry`]: polar coordinates, rates from a velocity or from the tracks, association
//!   of detections without ids (pure functions);
//! - [`tracks`]: the wiring: a decoded tracker topic → each message's people → the column.

pub mod geometry;
pub mod section;
pub mod tracks;

pub use section::PeopleSpec;
pub use tracks::PeopleTracks;

/// The frames column the section makes.
pub const COLUMN: &str = "observation.people";
