//! The rigid-body dynamics of a serial chain, `M(q) qddot + C(q, qdot) qdot +
//! g(q) = tau`: inverse dynamics by the recursive Newton-Euler algorithm, the
//! mass matrix by the composite rigid-body algorithm, and a Coriolis matrix
//! for which `Mdot - 2 C` is skew-symmetric (the property passivity-based laws
//! and backstepping rely on).

use nalgebra::{DMatrix, DVector, Isometry3, Vector3};
use servo_kinematics::{JointKind, SerialChain};

use crate::error::DynamicsError;
use crate::inertia::Inertia;
use crate::spatial::{Force, Motion};

/// The dynamics of a serial chain: each joint's body (everything the joint
/// moves up to the next joint, its inertia in the joint's moving frame) and
/// gravity in the chain's base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainDynamics {
    chain: SerialChain,
    bodies: Vec<Inertia>,
    gravity: Vector3<f64>,
}

/// `M(q)`, `C(q, qdot)` and `g(q)` at one state ([`ChainDynamics::rigid_body_terms`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBodyTerms {
    /// The mass matrix.
    pub mass: DMatrix<f64>,
    /// The Coriolis matrix, `Mdot - 2 C` skew-symmetric.
    pub coriolis: DMatrix<f64>,
    /// The gravity torques.
    pub gravity: DVector<f64>,
}

/// Per joint at some `q`: its moving frame in the previous one, and its motion
/// axis as a spatial vector of its own frame.
struct Walk {
    in_parent: Vec<Isometry3<f64>>,
    axes: Vec<Motion>,
}

impl ChainDynamics {
    /// The dynamics of `chain` with `bodies` (one per joint, in the joint's
    /// moving frame) under `gravity` (m/s^2, in the chain's base frame).
    pub fn new(
        chain: SerialChain,
        bodies: Vec<Inertia>,
        gravity: Vector3<f64>,
    ) -> Result<ChainDynamics, DynamicsError> {
        if bodies.len() != chain.dof() {
            return Err(DynamicsError::BodyCount {
                bodies: bodies.len(),
                joints: chain.dof(),
            });
        }
        if !gravity.iter().all(|g| g.is_finite()) {
            return Err(DynamicsError::BadGravity([gravity.x, gravity.y, gravity.z]));
        }
        Ok(ChainDynamics {
            chain,
            bodies,
            gravity,
        })
    }

    /// The chain.
    pub fn chain(&self) -> &SerialChain {
        &self.chain
    }

    /// Each joint's body, in its moving frame.
    pub fn bodies(&self) -> &[Inertia] {
        &self.bodies
    }

    /// Gravity in the base frame, m/s^2.
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// The same chain carrying `payload` (its inertia in the chain's tip frame)
    /// on the last joint's body.
    pub fn with_payload(&self, payload: &Inertia) -> ChainDynamics {
        let mut bodies = self.bodies.clone();
        if let Some(last) = bodies.last_mut() {
            *last = last.plus(&payload.to_parent(self.chain.tip()));
        }
        ChainDynamics {
            bodies,
            ..self.clone()
        }
    }

    /// The model a controller believes: every body's mass scaled by
    /// `mass_scale` and its inertia about its centre of mass by `inertia_scale`.
    pub fn scaled(
        &self,
        mass_scale: f64,
        inertia_scale: f64,
    ) -> Result<ChainDynamics, DynamicsError> {
        for (what, value) in [("mass", mass_scale), ("inertia", inertia_scale)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DynamicsError::BadScale { what, value });
            }
        }
        Ok(ChainDynamics {
            bodies: self
                .bodies
                .iter()
                .map(|b| b.scaled(mass_scale, inertia_scale))
                .collect(),
            ..self.clone()
        })
    }

    /// The joint torques (forces, for prismatic joints) that give the chain at
    /// `q` moving with `qdot` the acceleration `qddot`, under gravity: the
    /// recursive Newton-Euler algorithm in each joint's moving frame.
    pub fn inverse_dynamics(
        &self,
        q: &[f64],
        qdot: &[f64],
        qddot: &[f64],
    ) -> Result<DVector<f64>, DynamicsError> {
        let walk = self.walk(q)?;
        self.check("qdot", qdot)?;
        self.check("qddot", qddot)?;
        Ok(self.newton_euler(&walk, qdot, qddot))
    }

    /// `M(q)`, `C(q, qdot)` and `g(q)` from one walk of the chain: what a
    /// torque law needs every physics step.
    pub fn rigid_body_terms(
        &self,
        q: &[f64],
        qdot: &[f64],
    ) -> Result<RigidBodyTerms, DynamicsError> {
        let walk = self.walk(q)?;
        self.check("qdot", qdot)?;
        let rest = vec![0.0; self.chain.dof()];
        Ok(RigidBodyTerms {
            mass: self.composite_mass(&walk),
            coriolis: self.coriolis(&walk, qdot),
            gravity: self.newton_euler(&walk, &rest, &rest),
        })
    }

    /// The recursive Newton-Euler algorithm on a checked walk and rates.
    fn newton_euler(&self, walk: &Walk, qdot: &[f64], qddot: &[f64]) -> DVector<f64> {
        let n = self.chain.dof();
        let mut forces = Vec::with_capacity(n);
        // Gravity as an upward acceleration of the base: every body feels it.
        let mut velocity = Motion::default();
        let mut acceleration = Motion::new(Vector3::zeros(), -self.gravity);
        for i in 0..n {
            let joint_velocity = walk.axes[i] * qdot[i];
            velocity = velocity.to_child(&walk.in_parent[i]) + joint_velocity;
            acceleration = acceleration.to_child(&walk.in_parent[i])
                + walk.axes[i] * qddot[i]
                + velocity.cross_motion(&joint_velocity);
            let body = &self.bodies[i];
            forces.push(body.times(&acceleration) + velocity.cross_force(&body.times(&velocity)));
        }
        let mut torques = DVector::zeros(n);
        let mut transmitted = Force::default();
        for i in (0..n).rev() {
            transmitted += forces[i];
            torques[i] = walk.axes[i].dot(&transmitted);
            transmitted = transmitted.to_parent(&walk.in_parent[i]);
        }
        torques
    }

    /// `g(q)`: the torques that hold the chain still at `q`.
    pub fn gravity_torques(&self, q: &[f64]) -> Result<DVector<f64>, DynamicsError> {
        let rest = vec![0.0; self.chain.dof()];
        self.inverse_dynamics(q, &rest, &rest)
    }

    /// `M(q)`, symmetric positive definite: the composite rigid-body algorithm.
    pub fn mass_matrix(&self, q: &[f64]) -> Result<DMatrix<f64>, DynamicsError> {
        Ok(self.composite_mass(&self.walk(q)?))
    }

    /// The composite rigid-body algorithm on a checked walk.
    fn composite_mass(&self, walk: &Walk) -> DMatrix<f64> {
        let n = self.chain.dof();
        // composite[i]: everything joint i moves, in its frame.
        let mut composite = self.bodies.clone();
        for i in (1..n).rev() {
            let carried = composite[i].to_parent(&walk.in_parent[i]);
            composite[i - 1] = composite[i - 1].plus(&carried);
        }
        let mut mass = DMatrix::zeros(n, n);
        for i in 0..n {
            let mut force = composite[i].times(&walk.axes[i]);
            mass[(i, i)] = walk.axes[i].dot(&force);
            for j in (0..i).rev() {
                force = force.to_parent(&walk.in_parent[j + 1]);
                let entry = walk.axes[j].dot(&force);
                mass[(i, j)] = entry;
                mass[(j, i)] = entry;
            }
        }
        mass
    }

    /// A Coriolis matrix `C(q, qdot)`: `C qdot` is the velocity part of the
    /// inverse dynamics, and `Mdot - 2 C` is skew-symmetric. With `J_b` body
    /// `b`'s spatial Jacobian and `I_b` its spatial inertia (base frame),
    /// `M = sum J_b^T I_b J_b` and
    /// `C = sum J_b^T (I_b Jdot_b + 1/2 ((v_b x*) I_b + (I_b v_b) xbar* - I_b (v_b x)) J_b)`,
    /// where `(f xbar*) u = u x* f` is skew-symmetric (Echeandia and Wensing,
    /// 2021): the symmetric part of the derivative of `I_b` is split evenly
    /// between `C` and `C^T`, the skew part makes `C qdot` the bias.
    pub fn coriolis_matrix(&self, q: &[f64], qdot: &[f64]) -> Result<DMatrix<f64>, DynamicsError> {
        let walk = self.walk(q)?;
        self.check("qdot", qdot)?;
        Ok(self.coriolis(&walk, qdot))
    }

    /// [`ChainDynamics::coriolis_matrix`] on a checked walk and rates.
    fn coriolis(&self, walk: &Walk, qdot: &[f64]) -> DMatrix<f64> {
        let n = self.chain.dof();
        // Base-frame quantities of each joint: its pose, axis, the velocity of its
        // body and the rate of its axis.
        let mut pose = Isometry3::identity();
        let mut axes = Vec::with_capacity(n);
        let mut axis_rates = Vec::with_capacity(n);
        let mut velocity = Motion::default();
        let mut coriolis = DMatrix::zeros(n, n);
        let mut columns = Vec::with_capacity(n);
        let joints = walk
            .in_parent
            .iter()
            .zip(&walk.axes)
            .zip(qdot)
            .zip(&self.bodies);
        for (b, (((in_parent, own_axis), rate), own_body)) in joints.enumerate() {
            pose *= in_parent;
            let axis = own_axis.to_parent(&pose);
            velocity = velocity + axis * *rate;
            axis_rates.push(velocity.cross_motion(&axis));
            axes.push(axis);
            let body = own_body.to_parent(&pose);
            let momentum = body.times(&velocity);
            columns.clear();
            columns.extend((0..=b).map(|k| {
                let s = &axes[k];
                let symmetric_half = (velocity.cross_force(&body.times(s))
                    + s.cross_force(&momentum)
                    + -body.times(&velocity.cross_motion(s)))
                    * 0.5;
                body.times(&axis_rates[k]) + symmetric_half
            }));
            for j in 0..=b {
                for (k, column) in columns.iter().enumerate() {
                    coriolis[(j, k)] += axes[j].dot(column);
                }
            }
        }
        coriolis
    }

    /// Each joint's frame in its parent and axis at `q`, after checking `q`.
    fn walk(&self, q: &[f64]) -> Result<Walk, DynamicsError> {
        self.check("q", q)?;
        let joints = self.chain.joints();
        Ok(Walk {
            in_parent: joints
                .iter()
                .zip(q)
                .map(|(joint, &qi)| joint.frame_in_parent(qi))
                .collect(),
            axes: joints
                .iter()
                .map(|joint| match joint.kind {
                    JointKind::Revolute => Motion::new(joint.axis.into_inner(), Vector3::zeros()),
                    JointKind::Prismatic => Motion::new(Vector3::zeros(), joint.axis.into_inner()),
                })
                .collect(),
        })
    }

    /// One finite value per joint in `values` (`what` names the vector).
    fn check(&self, what: &'static str, values: &[f64]) -> Result<(), DynamicsError> {
        if values.len() != self.chain.dof() {
            return Err(DynamicsError::WrongLength {
                what,
                expected: self.chain.dof(),
                got: values.len(),
            });
        }
        match values.iter().position(|v| !v.is_finite()) {
            Some(i) => Err(DynamicsError::NonFinite {
                what,
                joint: self.chain.joints()[i].name.clone(),
                value: values[i],
            }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use servo_kinematics::{Joint, JointLimits};

    fn vector(rng: &mut ChaCha8Rng, scale: f64) -> Vector3<f64> {
        Vector3::from_fn(|_, _| rng.random_range(-scale..scale))
    }

    /// A random chain of `n` joints (one in four prismatic), random bodies.
    pub(crate) fn random_model(rng: &mut ChaCha8Rng, n: usize) -> ChainDynamics {
        let joints = (0..n)
            .map(|i| {
                let kind = if rng.random_bool(0.25) {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                let origin = Isometry3::from_parts(
                    Translation3::from(vector(rng, 0.3)),
                    UnitQuaternion::from_scaled_axis(vector(rng, 2.0)),
                );
                Joint::new(
                    format!("j{i}"),
                    kind,
                    origin,
                    vector(rng, 1.0),
                    JointLimits::UNLIMITED,
                )
                .unwrap()
            })
            .collect();
        let tip = Isometry3::from_parts(
            Translation3::from(vector(rng, 0.1)),
            UnitQuaternion::from_scaled_axis(vector(rng, 1.0)),
        );
        let chain = SerialChain::new(joints, tip).unwrap();
        let bodies = (0..n)
            .map(|i| random_body(rng, &format!("body {i}")))
            .collect();
        ChainDynamics::new(chain, bodies, Vector3::new(0.0, 0.0, -9.81)).unwrap()
    }

    /// A body of 0.5-5 kg, its principal moments those of a random box.
    fn random_body(rng: &mut ChaCha8Rng, name: &str) -> Inertia {
        let mass = rng.random_range(0.5..5.0);
        let sides = Vector3::from_fn(|_, _| rng.random_range(0.02..0.3));
        let box_moment = |a: f64, b: f64| mass * (a * a + b * b) / 12.0;
        let principal = Matrix3::from_diagonal(&Vector3::new(
            box_moment(sides.y, sides.z),
            box_moment(sides.x, sides.z),
            box_moment(sides.x, sides.y),
        ));
        let axes = Rotation3::from_scaled_axis(vector(rng, 3.0));
        let tensor = axes.matrix() * principal * axes.matrix().transpose();
        Inertia::new(
            name,
            mass,
            vector(rng, 0.2),
            (tensor + tensor.transpose()) / 2.0,
        )
        .unwrap()
    }

    pub(crate) fn joints(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-scale..scale)).collect()
    }

    type Scene = (ChainDynamics, Vec<f64>, Vec<f64>, Vec<f64>);

    /// 200 random chains of 1-7 joints, each at a random state (q, qdot, qddot).
    fn scenes(seed: u64) -> impl Iterator<Item = Scene> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..200).map(move |_| {
            let n = rng.random_range(1..=7);
            let model = random_model(&mut rng, n);
            let q = joints(&mut rng, n, 3.0);
            let qdot = joints(&mut rng, n, 2.0);
            let qddot = joints(&mut rng, n, 5.0);
            (model, q, qdot, qddot)
        })
    }

    /// `M` along the motion `qdot` from `q`, differentiated centrally with step `h`.
    fn mass_matrix_rate(model: &ChainDynamics, q: &[f64], qdot: &[f64], h: f64) -> DMatrix<f64> {
        let at = |s: f64| {
            let moved: Vec<f64> = q.iter().zip(qdot).map(|(q, v)| q + s * v).collect();
            model.mass_matrix(&moved).unwrap()
        };
        (at(h) - at(-h)) / (2.0 * h)
    }

    // Tolerances: torques here are O(10) N m, each entry a sum of a few dozen
    // products, so 1e-9 relative is about a thousand round-offs and far below
    // any term a wrong formula would drop. Central differences with h = 1e-5
    // err by O(h^2) ~ 1e-10 of the third derivative's size, well under 1e-7.

    #[test]
    fn the_mass_matrix_is_symmetric_positive_definite() {
        for (model, q, _, _) in scenes(1) {
            let m = model.mass_matrix(&q).unwrap();
            assert!((&m - m.transpose()).amax() < 1e-12);
            let smallest = m.clone().symmetric_eigenvalues().min();
            assert!(smallest > 0.0, "smallest eigenvalue {smallest}: {m}");
        }
    }

    #[test]
    fn inverse_dynamics_is_the_mass_matrix_the_coriolis_matrix_and_gravity() {
        for (model, q, qdot, qddot) in scenes(2) {
            let tau = model.inverse_dynamics(&q, &qdot, &qddot).unwrap();
            let m = model.mass_matrix(&q).unwrap();
            let c = model.coriolis_matrix(&q, &qdot).unwrap();
            let g = model.gravity_torques(&q).unwrap();
            let sum =
                m * DVector::from_column_slice(&qddot) + c * DVector::from_column_slice(&qdot) + g;
            assert!(
                (&tau - &sum).amax() < 1e-9 * (1.0 + tau.amax()),
                "{tau} against {sum}"
            );
        }
    }

    #[test]
    fn mdot_minus_twice_the_coriolis_matrix_is_skew_symmetric() {
        for (model, q, qdot, _) in scenes(3) {
            let mdot = mass_matrix_rate(&model, &q, &qdot, 1e-5);
            let n = &mdot - 2.0 * model.coriolis_matrix(&q, &qdot).unwrap();
            assert!(
                (&n + n.transpose()).amax() < 1e-7 * (1.0 + mdot.amax()),
                "{n}"
            );
        }
    }

    #[test]
    fn the_energy_rate_is_the_power_of_the_torques() {
        // d/dt (1/2 qdot^T M qdot + U) = qdot^T tau: the kinetic energy's rate
        // qdot^T (M qddot + 1/2 Mdot qdot) plus gravity's qdot^T g is the power
        // of RNEA(q, qdot, qddot). The RNEA against the CRBA alone, without C.
        for (model, q, qdot, qddot) in scenes(4) {
            let mdot = mass_matrix_rate(&model, &q, &qdot, 1e-5);
            let (v, a) = (
                DVector::from_column_slice(&qdot),
                DVector::from_column_slice(&qddot),
            );
            let m = model.mass_matrix(&q).unwrap();
            let g = model.gravity_torques(&q).unwrap();
            let rate = v.dot(&(m * &a)) + 0.5 * v.dot(&(mdot * &v)) + v.dot(&g);
            let power = v.dot(&model.inverse_dynamics(&q, &qdot, &qddot).unwrap());
            assert!(
                (rate - power).abs() < 1e-7 * (1.0 + power.abs()),
                "{rate} against {power}"
            );
        }
    }

    #[test]
    fn gravity_torques_are_the_gradient_of_the_potential_energy() {
        // g(q) = dU/dq, U = -sum m_b gravity . com_b (base frame).
        let h = 1e-6;
        for (model, q, _, _) in scenes(5) {
            let potential = |q: &[f64]| {
                let mut frames = Vec::new();
                model.chain().link_frames(q, &mut frames).unwrap();
                model
                    .bodies()
                    .iter()
                    .zip(&frames)
                    .map(|(b, frame)| -b.mass * model.gravity().dot(&b.to_parent(frame).com))
                    .sum::<f64>()
            };
            let g = model.gravity_torques(&q).unwrap();
            for i in 0..q.len() {
                let (mut plus, mut minus) = (q.clone(), q.clone());
                plus[i] += h;
                minus[i] -= h;
                let gradient = (potential(&plus) - potential(&minus)) / (2.0 * h);
                assert!(
                    (g[i] - gradient).abs() < 1e-7 * (1.0 + gradient.abs()),
                    "joint {i}: {} against {gradient}",
                    g[i]
                );
            }
        }
    }

    #[test]
    fn one_walk_gives_the_terms_each_method_gives() {
        for (model, q, qdot, _) in scenes(9) {
            let terms = model.rigid_body_terms(&q, &qdot).unwrap();
            assert_eq!(terms.mass, model.mass_matrix(&q).unwrap());
            assert_eq!(terms.coriolis, model.coriolis_matrix(&q, &qdot).unwrap());
            assert_eq!(terms.gravity, model.gravity_torques(&q).unwrap());
        }
    }

    #[test]
    fn a_payload_adds_its_weight_at_the_tip() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let model = random_model(&mut rng, 6);
        let q = joints(&mut rng, 6, 3.0);
        let payload = Inertia::point(2.0, Vector3::new(0.0, 0.0, 0.05));
        // The extra holding torque is that of 2 kg at the payload's point,
        // -J(point)^T (m gravity), J its linear Jacobian.
        let mut jacobian = nalgebra::Matrix6xX::zeros(6);
        model
            .chain()
            .jacobian(&q, &payload.com, &mut jacobian)
            .unwrap();
        let expected = jacobian.fixed_rows::<3>(0).transpose() * (-model.gravity() * 2.0);
        let extra = model.with_payload(&payload).gravity_torques(&q).unwrap()
            - model.gravity_torques(&q).unwrap();
        assert!((extra - &expected).amax() < 1e-9, "{expected}");
    }

    #[test]
    fn a_scaled_model_scales_its_torques() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let model = random_model(&mut rng, 5);
        let (q, qdot, qddot) = (
            joints(&mut rng, 5, 3.0),
            joints(&mut rng, 5, 2.0),
            joints(&mut rng, 5, 5.0),
        );
        let tau = model.inverse_dynamics(&q, &qdot, &qddot).unwrap();
        let scaled = model.scaled(1.3, 1.3).unwrap();
        let scaled_tau = scaled.inverse_dynamics(&q, &qdot, &qddot).unwrap();
        assert!((scaled_tau - tau * 1.3).amax() < 1e-9);
    }

    #[test]
    fn bad_input_is_refused_by_name() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let model = random_model(&mut rng, 3);
        let error = model.inverse_dynamics(&[0.0; 3], &[0.0, f64::NAN, 0.0], &[0.0; 3]);
        assert_eq!(
            error.unwrap_err().to_string(),
            "qdot of joint `j1` is NaN: expected finite"
        );
        let error = model.mass_matrix(&[0.0; 2]).unwrap_err().to_string();
        assert_eq!(error, "q: expected 3 values (one per joint), got 2");
        let error = model.scaled(0.0, 1.0).unwrap_err().to_string();
        assert_eq!(error, "believed mass scale 0: expected finite and > 0");
        let error = ChainDynamics::new(model.chain().clone(), vec![], Vector3::zeros());
        assert!(error
            .unwrap_err()
            .to_string()
            .contains("0 body inertias for a chain of 3 joints"));
    }
}
