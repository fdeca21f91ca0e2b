//! Spatial motion and force vectors (Featherstone's algebra), each as an
//! angular and a linear part in one frame, and the change of frame along a
//! joint. Private to the crate: its API speaks joint vectors and matrices.

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

use nalgebra::{Isometry3, Vector3};

/// A spatial velocity or acceleration: the angular part and the linear part
/// of the point at the frame's origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Motion {
    pub angular: Vector3<f64>,
    pub linear: Vector3<f64>,
}

/// A spatial force: the moment about the frame's origin and the force.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Force {
    pub moment: Vector3<f64>,
    pub force: Vector3<f64>,
}

impl Motion {
    pub fn new(angular: Vector3<f64>, linear: Vector3<f64>) -> Self {
        Self { angular, linear }
    }

    /// `self x m`: the rate of change of the motion `m` fixed in a body moving with `self`.
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            angular: self.angular.cross(&m.angular),
            linear: self.angular.cross(&m.linear) + self.linear.cross(&m.angular),
        }
    }

    /// `self x* f`: the rate of change of the force `f` fixed in a body moving with `self`.
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            moment: self.angular.cross(&f.moment) + self.linear.cross(&f.force),
            force: self.angular.cross(&f.force),
        }
    }

    /// The power of `f` on this motion.
    pub fn dot(&self, f: &Force) -> f64 {
        self.angular.dot(&f.moment) + self.linear.dot(&f.force)
    }

    /// This motion, given in frame `B`, in frame `A`, where `pose` is `B`'s pose in `A`.
    pub fn to_parent(self, pose: &Isometry3<f64>) -> Motion {
        let angular = pose.rotation * self.angular;
        Motion {
            angular,
            linear: pose.rotation * self.linear + pose.translation.vector.cross(&angular),
        }
    }

    /// This motion, given in frame `A`, in frame `B`, where `pose` is `B`'s pose in `A`.
    pub fn to_child(self, pose: &Isometry3<f64>) -> Motion {
        let p = pose.translation.vector;
        Motion {
            angular: pose.rotation.inverse_transform_vector(&self.angular),
            linear: pose
                .rotation
                .inverse_transform_vector(&(self.linear + self.angular.cross(&p))),
        }
    }
}

impl Force {
    /// This force, given in frame `B`, in frame `A`, where `pose` is `B`'s pose in `A`.
    pub fn to_parent(self, pose: &Isometry3<f64>) -> Force {
        let force = pose.rotation * self.force;
        Force {
            moment: pose.rotation * self.moment + pose.translation.vector.cross(&force),
            force,
        }
    }
}

impl Add for Motion {
    type Output = Motion;
    fn add(self, m: Motion) -> Motion {
        Motion::new(self.angular + m.angular, self.linear + m.linear)
    }
}

impl Sub for Motion {
    type Output = Motion;
    fn sub(self, m: Motion) -> Motion {
        Motion::new(self.angular - m.angular, self.linear - m.linear)
    }
}

impl Mul<f64> for Motion {
    type Output = Motion;
    fn mul(self, s: f64) -> Motion {
        Motion::new(self.angular * s, self.linear * s)
    }
}

impl Add for Force {
    type Output = Force;
    fn add(self, f: Force) -> Force {
        Force {
            moment: self.moment + f.moment,
            force: self.force + f.force,
        }
    }
}

impl AddAssign for Force {
    fn add_assign(&mut self, f: Force) {
        *self = *self + f;
    }
}

impl Neg for Force {
    type Output = Force;
    fn neg(self) -> Force {
        Force {
            moment: -self.moment,
            force: -self.force,
        }
    }
}

impl Mul<f64> for Force {
    type Output = Force;
    fn mul(self, s: f64) -> Force {
        Force {
            moment: self.moment * s,
            force: self.force * s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 0.5),
            UnitQuaternion::from_euler_angles(0.4, -0.7, 1.1),
        )
    }

    #[test]
    fn a_change_of_frame_keeps_the_power_and_inverts() {
        let m = Motion::new(Vector3::new(0.1, 0.2, -0.3), Vector3::new(1.0, -2.0, 0.5));
        let f = Force {
            moment: Vector3::new(-0.4, 0.9, 0.2),
            force: Vector3::new(3.0, 0.1, -1.0),
        };
        let pose = pose();
        // Power is frame-free: m and f given in B, read in A.
        assert!((m.to_parent(&pose).dot(&f.to_parent(&pose)) - m.dot(&f)).abs() < 1e-12);
        let back = m.to_parent(&pose).to_child(&pose);
        assert!((back - m).angular.norm() < 1e-12 && (back - m).linear.norm() < 1e-12);
    }

    #[test]
    fn the_cross_products_are_the_derivatives_of_a_moving_frame() {
        // A motion fixed in a body turning with v: d/dt of its world coordinates
        // is v x m, by a central difference of the body's pose.
        let v = Motion::new(Vector3::new(0.3, -0.5, 0.8), Vector3::new(0.2, 0.1, -0.4));
        let m = Motion::new(Vector3::new(0.0, 0.6, 0.8), Vector3::new(0.5, 0.0, -0.1));
        let f = Force {
            moment: Vector3::new(0.7, -0.2, 0.1),
            force: Vector3::new(-0.3, 0.4, 0.9),
        };
        let h = 1e-6;
        // The body's pose after t, to first order (all a central difference sees).
        let displaced = |t: f64| {
            Isometry3::from_parts(
                Translation3::from(v.linear * t),
                UnitQuaternion::from_scaled_axis(v.angular * t),
            )
        };
        let dm = (m.to_parent(&displaced(h)) - m.to_parent(&displaced(-h))) * (0.5 / h);
        let expected = v.cross_motion(&m);
        assert!((dm - expected).angular.norm() < 1e-6, "{dm:?} {expected:?}");
        assert!((dm - expected).linear.norm() < 1e-6, "{dm:?} {expected:?}");
        let df = (f.to_parent(&displaced(h)) + -f.to_parent(&displaced(-h))) * (0.5 / h);
        let expected = v.cross_force(&f);
        assert!((df.moment - expected.moment).norm() < 1e-6);
        assert!((df.force - expected.force).norm() < 1e-6);
    }
}
