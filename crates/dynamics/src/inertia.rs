//! The inertia of a rigid body: its mass, centre of mass and rotational
//! inertia, in a frame of its own; moved between frames and summed.

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::error::DynamicsError;
use crate::spatial::{Force, Motion};

/// Mass, centre of mass and rotational inertia of a rigid body, in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass in kg, `>= 0`.
    pub mass: f64,
    /// The centre of mass, m.
    pub com: Vector3<f64>,
    /// The inertia tensor about the centre of mass, kg m^2, in this frame's axes.
    pub about_com: Matrix3<f64>,
}

/// How far an inertia tensor may be from symmetric, relative to its largest
/// entry: round-off of a rotated tensor, far below a typo.
const SYMMETRY_TOLERANCE: f64 = 1e-9;

impl Inertia {
    /// Nothing: no mass.
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        about_com: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A validated inertia: `mass` finite and `>= 0`, `com` finite, and
    /// `about_com` finite, symmetric and physical (its principal moments
    /// `>= 0` and each at most the sum of the other two). `what` names the
    /// body in the error.
    pub fn new(
        what: &str,
        mass: f64,
        com: Vector3<f64>,
        about_com: Matrix3<f64>,
    ) -> Result<Inertia, DynamicsError> {
        let bad = |why: String| {
            Err(DynamicsError::BadInertia {
                body: what.to_owned(),
                why,
            })
        };
        if !(mass.is_finite() && mass >= 0.0) {
            return bad(format!("mass {mass} kg: expected finite and >= 0"));
        }
        if !com.iter().all(|c| c.is_finite()) {
            return bad(format!(
                "centre of mass {:?}: expected finite",
                com.as_slice()
            ));
        }
        if !about_com.iter().all(|c| c.is_finite()) {
            return bad("inertia tensor: expected finite entries".into());
        }
        let scale = about_com.amax().max(f64::MIN_POSITIVE);
        if (about_com - about_com.transpose()).amax() > SYMMETRY_TOLERANCE * scale {
            return bad("inertia tensor: expected symmetric".into());
        }
        let moments = about_com.symmetric_eigenvalues();
        let total: f64 = moments.iter().sum();
        let slack = SYMMETRY_TOLERANCE * scale;
        if moments.iter().any(|&m| m < -slack || m > total - m + slack) {
            return bad(format!(
                "principal moments {:?} kg m^2: expected each >= 0 and at most the sum of the other two",
                moments.as_slice()
            ));
        }
        Ok(Inertia {
            mass,
            com,
            about_com,
        })
    }

    /// A point mass at `at`.
    pub fn point(mass: f64, at: Vector3<f64>) -> Inertia {
        Inertia {
            mass,
            com: at,
            about_com: Matrix3::zeros(),
        }
    }

    /// This inertia, given in frame `B`, in frame `A`, where `pose` is `B`'s pose in `A`.
    pub fn to_parent(self, pose: &Isometry3<f64>) -> Inertia {
        let r = pose.rotation.to_rotation_matrix();
        Inertia {
            mass: self.mass,
            com: (pose * nalgebra::Point3::from(self.com)).coords,
            about_com: r.matrix() * self.about_com * r.matrix().transpose(),
        }
    }

    /// The inertia of both bodies held together (in the same frame).
    pub fn plus(&self, other: &Inertia) -> Inertia {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return Inertia::ZERO;
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shifted = |body: &Inertia| body.about_com + parallel_axis(body.mass, &(body.com - com));
        Inertia {
            mass,
            com,
            about_com: shifted(self) + shifted(other),
        }
    }

    /// The mass scaled by `mass_scale` and the inertia about the centre of
    /// mass by `inertia_scale` (the centre of mass kept): a believed model's
    /// parameter error.
    pub fn scaled(&self, mass_scale: f64, inertia_scale: f64) -> Inertia {
        Inertia {
            mass: self.mass * mass_scale,
            com: self.com,
            about_com: self.about_com * inertia_scale,
        }
    }

    /// The inertia tensor about this frame's origin.
    pub fn about_origin(&self) -> Matrix3<f64> {
        self.about_com + parallel_axis(self.mass, &self.com)
    }

    /// The momentum of the body moving with `v`, or the force that gives it the
    /// spatial acceleration `v` from rest.
    pub(crate) fn times(&self, v: &Motion) -> Force {
        let linear = (v.linear + v.angular.cross(&self.com)) * self.mass;
        Force {
            moment: self.about_com * v.angular + self.com.cross(&linear),
            force: linear,
        }
    }
}

/// Steiner's term: the inertia of a point `mass` at `offset` about the origin.
fn parallel_axis(mass: f64, offset: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * offset.norm_squared() - offset * offset.transpose()) * mass
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn body() -> Inertia {
        Inertia::new(
            "body",
            2.5,
            Vector3::new(0.1, -0.05, 0.2),
            Matrix3::new(0.03, 0.001, -0.002, 0.001, 0.04, 0.003, -0.002, 0.003, 0.05),
        )
        .unwrap()
    }

    #[test]
    fn the_momentum_matches_a_sum_over_point_masses() {
        // The kinetic energy 1/2 v . (I v) of a body moving with v is
        // 1/2 m |v_com|^2 + 1/2 w . (I_com w).
        let b = body();
        let v = Motion::new(Vector3::new(0.3, -0.4, 0.5), Vector3::new(1.0, 0.2, -0.7));
        let energy = 0.5 * v.dot(&b.times(&v));
        let v_com = v.linear + v.angular.cross(&b.com);
        let expected =
            0.5 * b.mass * v_com.norm_squared() + 0.5 * v.angular.dot(&(b.about_com * v.angular));
        assert!((energy - expected).abs() < 1e-12, "{energy} {expected}");
    }

    #[test]
    fn moving_a_body_between_frames_keeps_its_energy() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.4, 0.1, -0.3),
            UnitQuaternion::from_euler_angles(0.2, 0.9, -0.5),
        );
        let b = body();
        let v = Motion::new(Vector3::new(0.3, -0.4, 0.5), Vector3::new(1.0, 0.2, -0.7));
        let here = v.dot(&b.times(&v));
        let there = v
            .to_parent(&pose)
            .dot(&b.to_parent(&pose).times(&v.to_parent(&pose)));
        assert!((here - there).abs() < 1e-12, "{here} {there}");
    }

    #[test]
    fn two_bodies_together_add_their_inertias_about_any_point() {
        let a = body();
        let b = Inertia::new(
            "b",
            0.7,
            Vector3::new(-0.3, 0.2, 0.1),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.025)),
        )
        .unwrap();
        let both = a.plus(&b);
        assert!((both.about_origin() - (a.about_origin() + b.about_origin())).amax() < 1e-12);
        assert!((both.mass - 3.2).abs() < 1e-15);
    }

    #[test]
    fn unphysical_inertias_are_refused_by_name() {
        let diag = |x, y, z| Matrix3::from_diagonal(&Vector3::new(x, y, z));
        for (mass, tensor, what) in [
            (-1.0, diag(0.1, 0.1, 0.1), "mass -1"),
            (f64::NAN, diag(0.1, 0.1, 0.1), "mass NaN"),
            (1.0, diag(0.1, 0.1, 0.3), "principal moments"),
            (1.0, diag(-0.1, 0.1, 0.1), "principal moments"),
            (
                1.0,
                Matrix3::new(0.1, 0.05, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1),
                "symmetric",
            ),
        ] {
            let error = Inertia::new("link_3", mass, Vector3::zeros(), tensor)
                .unwrap_err()
                .to_string();
            assert!(error.contains("link_3") && error.contains(what), "{error}");
        }
    }
}
