//! Rotations and rigid transforms for trajectory fields, pure math on f64: quaternions
//! (x, y, z, w; Hamilton product, as ROS stores them), tf2's Euler angles computed the way
//! scipy's `Rotation.as_euler("ZYX")` computes them (so values near the poles agree), the
//! shortest-path slerp scipy's `Slerp` does, and angle unwrapping as `numpy.unwrap` does.

use std::f64::consts::PI;

/// A rotation as a quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quat {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quat {
    pub const IDENTITY: Quat = Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    pub fn new(x: f64, y: f64, z: f64, w: f64) -> Quat {
        Quat { x, y, z, w }
    }

    /// The unit quaternion of the same rotation; `None` for a zero or non-finite one (an
    /// uninitialised orientation is no rotation).
    pub fn normalized(self) -> Option<Quat> {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        (n.is_finite() && n > 0.0).then(|| Quat::new(self.x / n, self.y / n, self.z / n, self.w / n))
    }

    /// `self · other`: first `other`, then `self`.
    pub fn mul(self, o: Quat) -> Quat {
        Quat {
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
        }
    }

    /// The inverse of a unit quaternion.
    pub fn conj(self) -> Quat {
        Quat::new(-self.x, -self.y, -self.z, self.w)
    }

    fn neg(self) -> Quat {
        Quat::new(-self.x, -self.y, -self.z, -self.w)
    }

    /// `v` rotated by this (unit) quaternion.
    pub fn rotate(self, v: [f64; 3]) -> [f64; 3] {
        // v + 2w(u × v) + 2u × (u × v), u = (x, y, z)
        let u = [self.x, self.y, self.z];
        let c = cross(u, v);
        let cc = cross(u, c);
        [
            v[0] + 2.0 * (self.w * c[0] + cc[0]),
            v[1] + 2.0 * (self.w * c[1] + cc[1]),
            v[2] + 2.0 * (self.w * c[2] + cc[2]),
        ]
    }

    /// The same rotation with w ≥ 0 (of q and −q, the one with a non-negative w; at w = 0,
    /// the first non-zero of x, y, z positive), as scipy's `as_quat(canonical=True)`.
    pub fn canonical(self) -> Quat {
        let flip = if self.w != 0.0 {
            self.w < 0.0
        } else if self.x != 0.0 {
            self.x < 0.0
        } else if self.y != 0.0 {
            self.y < 0.0
        } else {
            self.z < 0.0
        };
        if flip {
            self.neg()
        } else {
            self
        }
    }

    /// (yaw, pitch, roll) with R = Rz(yaw)·Ry(pitch)·Rx(roll), tf2's getRPY convention, in
    /// [−π, π), as scipy's `as_euler("ZYX")` gives them, by scipy's own algorithm (Bernardes &
    /// Viollet 2022): at pitch = ±π/2 (within 1e-7) roll is 0 and yaw takes the whole turn.
    pub fn yaw_pitch_roll(self) -> [f64; 3] {
        let q = self.normalized().unwrap_or(Quat::IDENTITY);
        // scipy: intrinsic ZYX = extrinsic xyz, i = 0, j = 1, k = 2, sign = +1.
        let (a, b, c, d) = (q.w - q.y, q.x + q.z, q.y + q.w, q.z - q.x);
        let half_sum = b.atan2(a);
        let half_diff = d.atan2(c);
        let second = 2.0 * c.hypot(d).atan2(a.hypot(b));
        let eps = 1e-7;
        let (yaw, roll) = if second.abs() <= eps {
            (2.0 * half_sum, 0.0)
        } else if (second - PI).abs() <= eps {
            (2.0 * half_diff, 0.0)
        } else {
            (half_sum + half_diff, half_sum - half_diff)
        };
        [wrap(yaw), wrap(second - PI / 2.0), wrap(roll)]
    }
}

/// `(x + π) mod 2π − π` with a floored modulo, as numpy's `%`.
fn wrap(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The rotation a fraction `t` of the way from `a` to `b` along the shorter arc, as scipy's
/// `Slerp`: `a · exp(t · log(a⁻¹ b))`. `a` and `b` are unit quaternions.
pub fn slerp(a: Quat, b: Quat, t: f64) -> Quat {
    let mut d = a.conj().mul(b);
    if d.w < 0.0 {
        d = d.neg();
    }
    let s = (d.x * d.x + d.y * d.y + d.z * d.z).sqrt();
    let half = s.atan2(d.w);
    let scale = if s < 1e-12 {
        t / d.w.max(f64::MIN_POSITIVE)
    } else {
        (t * half).sin() / s
    };
    let step = Quat::new(d.x * scale, d.y * scale, d.z * scale, (t * half).cos());
    a.mul(step)
}

/// A rigid transform: `p_parent = rotation · p_child + translation` (a TF link, parent ←
/// child).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    pub translation: [f64; 3],
    pub rotation: Quat,
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        translation: [0.0; 3],
        rotation: Quat::IDENTITY,
    };

    /// `self ∘ other`: the transform from `other`'s child frame to `self`'s parent frame.
    pub fn then(self, other: Transform) -> Transform {
        let r = self.rotation.rotate(other.translation);
        Transform {
            translation: [
                self.translation[0] + r[0],
                self.translation[1] + r[1],
                self.translation[2] + r[2],
            ],
            rotation: self.rotation.mul(other.rotation),
        }
    }

    pub fn inverse(self) -> Transform {
        let q = self.rotation.conj();
        let t = q.rotate(self.translation);
        Transform {
            translation: [-t[0], -t[1], -t[2]],
            rotation: q,
        }
    }

    /// Translation linear, rotation slerp, a fraction `w` of the way from `self` to `other`.
    pub fn interpolate(self, other: Transform, w: f64) -> Transform {
        let lerp = |k: usize| self.translation[k] + (other.translation[k] - self.translation[k]) * w;
        Transform {
            translation: [lerp(0), lerp(1), lerp(2)],
            rotation: slerp(self.rotation, other.rotation, w),
        }
    }
}

/// Unwrap a sequence of angles in place, as `numpy.unwrap(p)` (period 2π, discontinuity π):
/// each jump larger than π is replaced by its equivalent within (−π, π], the corrections summed
/// along the sequence.
pub fn unwrap(p: &mut [f64]) {
    let mut correction = 0.0;
    let mut previous = match p.first() {
        Some(&x) => x,
        None => return,
    };
    for v in p.iter_mut().skip(1) {
        let raw = *v;
        let dd = raw - previous;
        let mut ddmod = (dd + PI).rem_euclid(2.0 * PI) - PI;
        if ddmod == -PI && dd > 0.0 {
            ddmod = PI;
        }
        let fix = if dd.abs() < PI { 0.0 } else { ddmod - dd };
        correction += fix;
        previous = raw;
        *v = raw + correction;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (quaternion x, y, z, w) → scipy 1.17.1 `Rotation.from_quat(q).as_euler("ZYX")`, printed
    /// with repr() by `tests/peers/gen_rotation_scipy.py`. Rows: generic rotations, both poles
    /// exactly, pitch within 1e-3 … 1e-9 of ±π/2 (inside and outside scipy's 1e-7 gimbal-lock
    /// band), an unnormalised, a negated and a w = 0 quaternion.
    #[allow(clippy::approx_constant)] // scipy's values as printed, π among them
    const SCIPY: &[([f64; 4], [f64; 3])] = include!("rotation_scipy.in");

    #[test]
    fn euler_angles_agree_with_scipy_also_near_the_poles() {
        for (q, want) in SCIPY {
            let got = Quat::new(q[0], q[1], q[2], q[3]).yaw_pitch_roll();
            for k in 0..3 {
                let d = (got[k] - want[k]).abs();
                // An angle of ±π is the same angle.
                let d = d.min((d - 2.0 * PI).abs());
                assert!(d < 1e-9, "q {q:?}: ours {got:?}, scipy {want:?}");
            }
        }
        assert!(SCIPY.len() >= 20);
    }

    fn rpy_quat(yaw: f64, pitch: f64, roll: f64) -> Quat {
        let z = Quat::new(0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos());
        let y = Quat::new(0.0, (pitch / 2.0).sin(), 0.0, (pitch / 2.0).cos());
        let x = Quat::new((roll / 2.0).sin(), 0.0, 0.0, (roll / 2.0).cos());
        z.mul(y).mul(x)
    }

    #[test]
    fn euler_angles_round_trip_away_from_the_poles() {
        for &(y, p, r) in &[(0.3, -0.2, 1.0), (-3.0, 1.2, -2.5), (3.1, 0.0, 0.0), (0.0, -1.5, 0.4)] {
            let got = rpy_quat(y, p, r).yaw_pitch_roll();
            for (g, w) in got.iter().zip([y, p, r]) {
                assert!((g - w).abs() < 1e-12, "{got:?} vs {:?}", (y, p, r));
            }
        }
        // At the pole yaw takes the whole turn (yaw − roll at +π/2).
        let got = rpy_quat(0.5, PI / 2.0, 0.2).yaw_pitch_roll();
        assert!((got[0] - 0.3).abs() < 1e-6 && got[2] == 0.0, "{got:?}");
    }

    #[test]
    fn composition_and_inverse() {
        let a = Transform {
            translation: [1.0, 2.0, 3.0],
            rotation: rpy_quat(0.4, 0.1, -0.3),
        };
        let b = Transform {
            translation: [-0.5, 0.25, 2.0],
            rotation: rpy_quat(-1.2, 0.7, 0.2),
        };
        let id = a.then(a.inverse());
        for k in 0..3 {
            assert!(id.translation[k].abs() < 1e-12);
        }
        assert!((id.rotation.canonical().w - 1.0).abs() < 1e-12);
        // A point through b then a equals the point through (a ∘ b).
        let p = [0.3, -0.7, 1.1];
        let via = a.rotation.rotate(b.rotation.rotate(p));
        let ab = a.then(b);
        let direct = ab.rotation.rotate(p);
        for k in 0..3 {
            let want = via[k] + a.translation[k] + a.rotation.rotate(b.translation)[k];
            assert!((direct[k] + ab.translation[k] - want).abs() < 1e-12);
        }
    }

    #[test]
    fn slerp_takes_the_short_way_and_hits_the_ends() {
        let a = rpy_quat(3.0, 0.0, 0.0);
        let b = rpy_quat(-3.0, 0.0, 0.0).neg(); // the other sign of a nearby rotation
        let mid = slerp(a, b, 0.5).yaw_pitch_roll();
        assert!((mid[0].abs() - PI).abs() < 1e-12, "{mid:?}");
        let end = slerp(a, b, 1.0);
        assert!((end.canonical().w - b.canonical().w).abs() < 1e-12);
        let same = slerp(a, a, 0.3);
        assert!((same.w - a.w).abs() < 1e-15 && (same.z - a.z).abs() < 1e-15);
        // A quarter of the way is a quarter of the angle.
        let q = slerp(Quat::IDENTITY, rpy_quat(1.0, 0.0, 0.0), 0.25).yaw_pitch_roll();
        assert!((q[0] - 0.25).abs() < 1e-12);
    }

    #[test]
    #[allow(clippy::approx_constant)] // numpy's values as printed
    fn unwrap_agrees_with_numpy() {
        // numpy.unwrap([0, 3, -3, -0.5, 3.2, 6.5, -9.0, 3*pi, -pi]) (numpy 2.4)
        let mut p = [0.0, 3.0, -3.0, -0.5, 3.2, 6.5, -9.0, 3.0 * PI, -PI];
        unwrap(&mut p);
        let want = [
            0.0,
            3.0,
            3.2831853071795862,
            5.783185307179586,
            3.2,
            0.21681469282041377,
            -2.7168146928204138,
            -3.141592653589793,
            -3.141592653589793,
        ];
        for (g, w) in p.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{p:?}");
        }
        let mut empty: [f64; 0] = [];
        unwrap(&mut empty);
    }
}
