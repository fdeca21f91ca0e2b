//! Chains from a Denavit-Hartenberg table (standard, "distal" convention), the
//! form in which many arms' kinematics are published.
//!
//! Row `i` gives `T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, with the
//! joint coordinate added to `theta_i` (revolute) or to `d_i` (prismatic). The
//! tip is DH frame `n`. Because `Rz` and `Tz` commute with the joint's own
//! motion about or along z, the chain's joint-origin form is
//! `origin_1 = Rz(theta_1) Tz(d_1)`,
//! `origin_i = Tx(a_(i-1)) Rx(alpha_(i-1)) Rz(theta_i) Tz(d_i)`,
//! `tip = Tx(a_n) Rx(alpha_n)`, every axis `z`.

use crate::chain::{ChainError, Joint, JointKind, JointLimits, SerialChain};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// One row of a standard DH table (lengths in m, angles in rad).
#[derive(Debug, Clone, PartialEq)]
pub struct DhRow {
    /// The joint's name in the chain.
    pub name: String,
    /// Revolute (`q` adds to `theta`) or prismatic (`q` adds to `d`).
    pub kind: JointKind,
    /// Offset along the new x axis (link length).
    pub a: f64,
    /// Rotation about the new x axis (link twist).
    pub alpha: f64,
    /// Offset along the previous z axis.
    pub d: f64,
    /// Rotation about the previous z axis at `q = 0` (joint offset).
    pub theta: f64,
    /// The joint's limits.
    pub limits: JointLimits,
}

/// The chain of a DH table, base = DH frame 0, tip = DH frame `n`.
///
/// Errors as [`SerialChain::new`]; a non-finite DH entry shows as a non-finite
/// origin of the joint of that row (or the tip, for the last row's `a`, `alpha`).
pub fn chain_from_dh(rows: &[DhRow]) -> Result<SerialChain, ChainError> {
    let mut joints = Vec::with_capacity(rows.len());
    let mut after_previous = Isometry3::identity();
    for row in rows {
        let origin = after_previous
            * Isometry3::from_parts(
                Translation3::new(0.0, 0.0, row.d),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), row.theta),
            );
        joints.push(Joint::new(
            row.name.clone(),
            row.kind,
            origin,
            Vector3::z(),
            row.limits,
        )?);
        after_previous = Isometry3::from_parts(
            Translation3::new(row.a, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), row.alpha),
        );
    }
    SerialChain::new(joints, after_previous)
}
