//! The thesis' hard-coded controller (§5.4.2), a reference row for the learners: the person
//! closest to the robot is the sole interaction target; the robot keeps a distance ρ* = 1.3 m
//! ("in accordance with standard proxemics") and a bearing φ* = 0° to them.
//!
//! The thesis gives the set-points, not the control law; ours is proportional and clipped:
//! `v = clamp(k_ρ (ρ − ρ*), ±v_max)`, `ω = clamp(k_φ (φ − φ*), ±ω_max)`; no one tracked → (0, 0).

use super::Person;
use crate::{AlgoError, Result};

/// Set-points, gains and limits of the hard-coded controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardCoded {
    /// ρ*, m.
    pub distance: f32,
    /// φ*, rad.
    pub bearing: f32,
    pub k_rho: f32,
    pub k_phi: f32,
    pub v_max: f32,
    pub w_max: f32,
}

impl Default for HardCoded {
    /// The thesis' set-points (1.3 m, 0°); gains and limits ours (those of the simulated pilot).
    fn default() -> Self {
        HardCoded {
            distance: 1.3,
            bearing: 0.0,
            k_rho: 0.8,
            k_phi: 1.5,
            v_max: 1.0,
            w_max: 1.0,
        }
    }
}

impl HardCoded {
    /// Checks the parameters; the error names the one that is wrong.
    pub fn validate(&self) -> Result<()> {
        for (name, x) in [
            ("distance", self.distance),
            ("k_rho", self.k_rho),
            ("k_phi", self.k_phi),
            ("v_max", self.v_max),
            ("w_max", self.w_max),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(AlgoError::config(format!(
                    "hard-coded controller: `{name}` must be a positive number, got {x}"
                )));
            }
        }
        if !self.bearing.is_finite() {
            return Err(AlgoError::config(format!(
                "hard-coded controller: `bearing` must be finite, got {}",
                self.bearing
            )));
        }
        Ok(())
    }

    /// The command (v, ω) for one perception step. People with a non-finite ρ or φ are ignored.
    pub fn command(&self, people: &[Person]) -> Result<[f32; 2]> {
        self.validate()?;
        let nearest = people
            .iter()
            .filter(|p| p.rho.is_finite() && p.phi.is_finite())
            .min_by(|a, b| a.rho.total_cmp(&b.rho));
        Ok(match nearest {
            None => [0.0, 0.0],
            Some(p) => {
                let dphi = wrap(p.phi - self.bearing);
                [
                    (self.k_rho * (p.rho - self.distance)).clamp(-self.v_max, self.v_max),
                    (self.k_phi * dphi).clamp(-self.w_max, self.w_max),
                ]
            }
        })
    }
}

/// Angle into [−π, π].
fn wrap(a: f32) -> f32 {
    let pi = std::f32::consts::PI;
    (a + pi).rem_euclid(2.0 * pi) - pi
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(rho: f32, phi: f32) -> Person {
        Person {
            rho,
            phi,
            rho_dot: 0.0,
            phi_dot: 0.0,
            primary: false,
        }
    }

    #[test]
    fn it_regulates_the_nearest_person_to_1_3_m_straight_ahead() {
        let c = HardCoded::default();
        assert_eq!(c.command(&[]).unwrap(), [0.0, 0.0]);
        assert_eq!(c.command(&[person(1.3, 0.0)]).unwrap(), [0.0, 0.0]);
        // The nearer one wins, whatever the primary flags or the order.
        let mut far = person(3.0, 1.0);
        far.primary = true;
        let [v, w] = c.command(&[far, person(1.8, -0.2)]).unwrap();
        assert!((v - 0.4).abs() < 1e-6 && (w + 0.3).abs() < 1e-6, "{v} {w}");
        // Too close: back off; far to the side: turn, clipped.
        let [v, w] = c.command(&[person(0.8, 3.0)]).unwrap();
        assert!((v + 0.4).abs() < 1e-6 && w == 1.0, "{v} {w}");
        let [v, _] = c.command(&[person(10.0, 0.0)]).unwrap();
        assert_eq!(v, 1.0);
    }

    #[test]
    fn bad_parameters_are_named() {
        let c = HardCoded {
            k_rho: f32::NAN,
            ..HardCoded::default()
        };
        assert!(c.command(&[]).unwrap_err().to_string().contains("k_rho"));
        let c = HardCoded {
            distance: 0.0,
            ..HardCoded::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("distance"));
    }
}
