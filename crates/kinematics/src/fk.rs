//! Forward kinematics and the geometric Jacobian.
//!
//! Both walk the chain once, `F_i = F_(i-1) * origin_i * motion_i(q_i)`, and
//! allocate nothing when the caller's buffers already have the chain's size.

use crate::error::KinematicsError;
use crate::{Joint, JointKind, SerialChain};
use nalgebra::{Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3};

impl SerialChain {
    /// The tip frame's pose in the base frame at `q`.
    pub fn tip_pose(&self, q: &[f64]) -> Result<Isometry3<f64>, KinematicsError> {
        self.walk(q, |_, _| ())
    }

    /// Every joint's moving frame `F_1 .. F_n` (the frame of the link each joint
    /// moves), then the tip frame, all in the base frame. `frames` is cleared and
    /// refilled with `dof() + 1` poses; it allocates only if its capacity is short.
    pub fn link_frames(
        &self,
        q: &[f64],
        frames: &mut Vec<Isometry3<f64>>,
    ) -> Result<(), KinematicsError> {
        frames.clear();
        let tip = self.walk(q, |_, frame| frames.push(*frame))?;
        frames.push(tip);
        Ok(())
    }

    /// The 6 x n geometric Jacobian of the point `point_in_tip` (coordinates in
    /// the tip frame; zero for the tip origin) in the base frame, rows
    /// `[v; w]`: `[v; w] = J qdot` with `v` the point's linear velocity and `w`
    /// the tip's angular velocity. Column `i` is `[z_i x (p - p_i); z_i]` for a
    /// revolute joint and `[z_i; 0]` for a prismatic one, `z_i` the joint axis
    /// and `p_i` the joint frame origin in the base frame.
    ///
    /// Writes into `jacobian` (reshaped, allocating, only when its column count
    /// is not `dof()`), and returns the tip pose, which the Jacobian needs anyway.
    pub fn jacobian(
        &self,
        q: &[f64],
        point_in_tip: &Vector3<f64>,
        jacobian: &mut Matrix6xX<f64>,
    ) -> Result<Isometry3<f64>, KinematicsError> {
        if !point_in_tip.iter().all(|c| c.is_finite()) {
            return Err(KinematicsError::NonFinite {
                what: "Jacobian point (tip-frame coordinates)",
            });
        }
        if jacobian.ncols() != self.dof() {
            *jacobian = Matrix6xX::zeros(self.dof());
        }
        // First pass: park each joint's origin and axis in its column; the
        // lever arm needs the point, known only at the end of the walk.
        let tip = self.walk(q, |i, frame| {
            let axis = frame.rotation * self.joints()[i].axis.into_inner();
            let mut column = jacobian.column_mut(i);
            column
                .fixed_rows_mut::<3>(0)
                .copy_from(&frame.translation.vector);
            column.fixed_rows_mut::<3>(3).copy_from(&axis);
        })?;
        let point = tip * nalgebra::Point3::from(*point_in_tip);
        for (i, joint) in self.joints().iter().enumerate() {
            let mut column = jacobian.column_mut(i);
            let origin: Vector3<f64> = column.fixed_rows::<3>(0).into_owned();
            let axis: Vector3<f64> = column.fixed_rows::<3>(3).into_owned();
            match joint.kind {
                JointKind::Revolute => {
                    column
                        .fixed_rows_mut::<3>(0)
                        .copy_from(&axis.cross(&(point.coords - origin)));
                }
                JointKind::Prismatic => {
                    column.fixed_rows_mut::<3>(0).copy_from(&axis);
                    column.fixed_rows_mut::<3>(3).fill(0.0);
                }
            }
        }
        Ok(tip)
    }

    /// The time derivative `Jdot` of [`SerialChain::jacobian`] for the tip
    /// origin as the chain moves with `qdot` through `q`, written into
    /// `rate` (reshaped like `jacobian`'s buffer). With `w_i` the angular
    /// velocity of joint `i`'s moving frame, `v_i` the velocity of its origin
    /// and `v` that of the tip: a revolute column's derivative is
    /// `[(w_i x z_i) x (p - p_i) + z_i x (v - v_i); w_i x z_i]` and a
    /// prismatic one's `[w_i x z_i; 0]` (the axis turns with the link that
    /// carries it). The torque laws need `Jdot qdot_d` to differentiate the
    /// resolved-rate reference.
    pub fn jacobian_rate(
        &self,
        q: &[f64],
        qdot: &[f64],
        rate: &mut Matrix6xX<f64>,
    ) -> Result<(), KinematicsError> {
        if qdot.len() != self.dof() {
            return Err(KinematicsError::WrongJointCount {
                expected: self.dof(),
                got: qdot.len(),
            });
        }
        if !qdot.iter().all(|v| v.is_finite()) {
            return Err(KinematicsError::NonFinite {
                what: "joint velocities",
            });
        }
        if rate.ncols() != self.dof() {
            *rate = Matrix6xX::zeros(self.dof());
        }
        let mut origins = Vec::with_capacity(self.dof());
        let mut axes = Vec::with_capacity(self.dof());
        let tip = self.walk(q, |i, frame| {
            origins.push(frame.translation.vector);
            axes.push(frame.rotation * self.joints()[i].axis.into_inner());
        })?;
        let tip_origin = tip.translation.vector;
        // One outward pass: the angular velocity of each moving frame and the
        // velocity of each joint origin, then the tip's.
        let (mut omega, mut velocity) = (Vector3::zeros(), Vector3::zeros());
        let mut origin_velocities = Vec::with_capacity(self.dof());
        let mut frame_omegas = Vec::with_capacity(self.dof());
        for (i, joint) in self.joints().iter().enumerate() {
            if i > 0 {
                velocity += omega.cross(&(origins[i] - origins[i - 1]));
            }
            origin_velocities.push(velocity);
            match joint.kind {
                JointKind::Revolute => omega += axes[i] * qdot[i],
                JointKind::Prismatic => velocity += axes[i] * qdot[i],
            }
            frame_omegas.push(omega);
        }
        let last = origins.last().copied().unwrap_or_else(Vector3::zeros);
        let tip_velocity = velocity + omega.cross(&(tip_origin - last));
        for (i, joint) in self.joints().iter().enumerate() {
            let axis_rate = frame_omegas[i].cross(&axes[i]);
            let mut column = rate.column_mut(i);
            match joint.kind {
                JointKind::Revolute => {
                    let linear = axis_rate.cross(&(tip_origin - origins[i]))
                        + axes[i].cross(&(tip_velocity - origin_velocities[i]));
                    column.fixed_rows_mut::<3>(0).copy_from(&linear);
                    column.fixed_rows_mut::<3>(3).copy_from(&axis_rate);
                }
                JointKind::Prismatic => {
                    column.fixed_rows_mut::<3>(0).copy_from(&axis_rate);
                    column.fixed_rows_mut::<3>(3).fill(0.0);
                }
            }
        }
        Ok(())
    }

    /// Checks `q` against the chain: one finite value per joint.
    pub(crate) fn check_positions(&self, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() != self.dof() {
            return Err(KinematicsError::WrongJointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        match q.iter().position(|v| !v.is_finite()) {
            Some(i) => Err(KinematicsError::NonFiniteJointPosition {
                joint: self.joints()[i].name.clone(),
                value: q[i],
            }),
            None => Ok(()),
        }
    }

    /// Walks the chain at `q`, calling `visit(i, F_i)` with each joint's moving
    /// frame, and returns the tip pose.
    fn walk(
        &self,
        q: &[f64],
        mut visit: impl FnMut(usize, &Isometry3<f64>),
    ) -> Result<Isometry3<f64>, KinematicsError> {
        self.check_positions(q)?;
        let mut frame = Isometry3::identity();
        for (i, (joint, &qi)) in self.joints().iter().zip(q).enumerate() {
            frame *= joint.frame_in_parent(qi);
            visit(i, &frame);
        }
        Ok(frame * self.tip())
    }
}

impl Joint {
    /// The joint's moving frame at `q` in the previous joint's moving frame (or
    /// the base, for the first joint): `origin * motion(q)`.
    pub fn frame_in_parent(&self, q: f64) -> Isometry3<f64> {
        let motion = match self.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        };
        self.origin * motion
    }
}
