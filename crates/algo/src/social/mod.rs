//! Social behaviour cloning (thesis chapter 5, DBSoC and its baselines): what the robot perceives
//! of the people around it and the inputs the learners are built from.
//!
//! A [`Person`] is one tracked person in the robot frame, exactly the struct of a frames table's
//! `observation.people` column (`table::tables::person_type`); a perception step is a
//! `Vec<Person>` of any length (people come and go, detections are missed or false).
//!
//! - [`hardcoded`]: the thesis' hard-coded controller (nearest person at 1.3 m, 0°).
//! - [`image`]: DBSoC's ternary image of a perception step.
//! - [`vector`]: the fixed-length vector of eq 5.1 (K people with validity bits) and its
//!   stacking over T steps, the baselines' input.

pub(crate) mod hardcoded;
pub(crate) mod image;
pub(crate) mod vector;
pub use hardcoded::HardCoded;
pub use image::{ImageSpec, Renderer};
pub use vector::{stacked, step, FEATURES, GBR_PEOPLE, GBR_STEPS};

/// One tracked person in the robot frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    /// Range, m.
    pub rho: f32,
    /// Bearing, rad, counter-clockwise from the robot's heading.
    pub phi: f32,
    /// Range rate, m/s.
    pub rho_dot: f32,
    /// Bearing rate, rad/s.
    pub phi_dot: f32,
    /// The person (or group centre) the pilot attends to.
    pub primary: bool,
}

/// One demonstration as the social learners take it: per frame, the tracked people and the
/// pilot's command.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Episode {
    /// `episode_index` in the frames table.
    pub episode_index: i64,
    /// Per frame, the people tracked at that step (any number, in the order recorded).
    pub people: Vec<Vec<Person>>,
    /// Per frame, the command (v m/s, ω rad/s).
    pub actions: Vec<[f32; 2]>,
}

impl Episode {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}
