//! Social behaviour cloning (thesis chapter 5, DBSoC and its baselines): what the robot perceives
//! of the people around it and the inputs the learners are built from.
//!
//! A [`Person`] is one tracked person in the robot frame, exactly the struct of a frames table's
//! `observation.people` column (`table::tables::person_type`); a perception step is a
//! `Vec<Person>` of any length (people come and go, detections are missed or false).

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
