//! Joint-velocity tracking at the torque interface: the baseline law that
//! turns the resolved-rate IK's desired joint velocities into torques.

use nalgebra::DVector;

use crate::error::DynamicsError;
use crate::model::ChainDynamics;

/// Computed torque on a joint-velocity reference: with `s = qdot - qdot_d`,
/// `tau = M(q) (qddot_d - k s) + C(q, qdot) qdot_d + g(q)` on the believed
/// model. With an exact model the closed loop is `M (sdot + k s) = -C s`, and
/// `V_s = s^T M s / 2` decays as `dV_s/dt = -k s^T M s = -2 k V_s` (the
/// skew-symmetry of `Mdot - 2C`): `s` falls as `e^(-k t)` in the inertia metric.
#[derive(Debug, Clone, PartialEq)]
pub struct ComputedTorque {
    model: ChainDynamics,
    gain_per_s: f64,
}

impl ComputedTorque {
    /// The law on the believed `model` with tracking gain `gain_per_s` (1/s,
    /// finite and > 0).
    pub fn new(model: ChainDynamics, gain_per_s: f64) -> Result<ComputedTorque, DynamicsError> {
        if !(gain_per_s.is_finite() && gain_per_s > 0.0) {
            return Err(DynamicsError::BadGain(gain_per_s));
        }
        Ok(ComputedTorque { model, gain_per_s })
    }

    /// The believed model.
    pub fn model(&self) -> &ChainDynamics {
        &self.model
    }

    /// The torques at the measured `q`, `qdot` that track `qdot_desired`,
    /// whose rate is `qddot_desired`.
    pub fn torques(
        &self,
        q: &[f64],
        qdot: &[f64],
        qdot_desired: &[f64],
        qddot_desired: &[f64],
    ) -> Result<DVector<f64>, DynamicsError> {
        let v = DVector::from_column_slice(qdot);
        let v_d = DVector::from_column_slice(qdot_desired);
        let a_d = DVector::from_column_slice(qddot_desired);
        let acceleration = a_d - (&v - &v_d) * self.gain_per_s;
        let terms = self.model.rigid_body_terms(q, qdot)?;
        Ok(terms.mass * acceleration + terms.coriolis * v_d + terms.gravity)
    }
}

/// Integral action on a joint-velocity reference, for either torque law:
/// with `q_d` the integral of `qdot_d` from the start of servoing and
/// `e_q = q - q_d`, the law tracks `qdot_r = qdot_d - L e_q` (whose rate is
/// `qddot_d - L (qdot - qdot_d)`, known from the encoders) in place of
/// `qdot_d`. A constant torque error `d` (a gravity error of the believed
/// masses) then leaves `qdot - qdot_d -> 0` and a constant `e_q` in place of
/// the joint-velocity bias that pure velocity tracking keeps. `L = 0` is the
/// law without it. The backstepping proof covers `L = 0` only
/// (docs/control-backstepping.md, "Integral action").
#[derive(Debug, Clone, PartialEq)]
pub struct IntegralReference {
    gain_per_s: f64,
    q_desired: Vec<f64>,
}

impl IntegralReference {
    /// Integral action of gain `gain_per_s` (1/s, finite and >= 0) for a
    /// chain of `dof` joints.
    pub fn new(gain_per_s: f64, dof: usize) -> Result<IntegralReference, DynamicsError> {
        if !(gain_per_s.is_finite() && gain_per_s >= 0.0) {
            return Err(DynamicsError::BadParameter {
                what: "integral gain",
                value: gain_per_s,
                expected: "finite and >= 0 1/s",
            });
        }
        Ok(IntegralReference {
            gain_per_s,
            q_desired: vec![0.0; dof],
        })
    }

    /// Servoing starts at the measured `q`: `e_q = 0`.
    pub fn reset(&mut self, q: &[f64]) {
        self.q_desired.copy_from_slice(q);
    }

    /// `(qdot_r, qddot_r)` at the measured `q`, `qdot` for the reference
    /// `qdot_d` whose rate is `qddot_d`.
    pub fn shape(
        &self,
        q: &[f64],
        qdot: &[f64],
        qdot_desired: &DVector<f64>,
        qddot_desired: &DVector<f64>,
    ) -> (DVector<f64>, DVector<f64>) {
        let l = self.gain_per_s;
        let e_q = DVector::from_fn(q.len(), |i, _| q[i] - self.q_desired[i]);
        let s = DVector::from_column_slice(qdot) - qdot_desired;
        (qdot_desired - e_q * l, qddot_desired - s * l)
    }

    /// `q_d` moves on with `qdot_d` over a step of `dt`.
    pub fn advance(&mut self, qdot_desired: &[f64], dt: f64) {
        for (q, v) in self.q_desired.iter_mut().zip(qdot_desired) {
            *q += v * dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::tests::{joints, random_model};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// `qddot` of the exact `model` under `tau`: `M^-1 (tau - C qdot - g)`.
    fn forward(model: &ChainDynamics, q: &[f64], qdot: &[f64], tau: &DVector<f64>) -> DVector<f64> {
        let m = model.mass_matrix(q).unwrap();
        let bias = model
            .inverse_dynamics(q, qdot, &vec![0.0; q.len()])
            .unwrap();
        m.lu().solve(&(tau - bias)).unwrap()
    }

    #[test]
    fn with_the_exact_model_the_velocity_error_decays_at_the_gain_in_the_inertia_metric() {
        // RK4 of the arm under the law for 0.4 s at 1e-4 s (error ~h^4, far
        // below 1e-6), a constant reference: V_s = s^T M s / 2 must follow
        // V_s(0) e^(-2 k t) to integration error at every step.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..5 {
            let model = random_model(&mut rng, 5);
            let law = ComputedTorque::new(model.clone(), 8.0).unwrap();
            let target = joints(&mut rng, 5, 1.0);
            let rest = vec![0.0; 5];
            let mut q = DVector::from_vec(joints(&mut rng, 5, 2.0));
            let mut v = DVector::from_vec(joints(&mut rng, 5, 1.0));
            let rate = |q: &DVector<f64>, v: &DVector<f64>| {
                let tau = law
                    .torques(q.as_slice(), v.as_slice(), &target, &rest)
                    .unwrap();
                forward(&model, q.as_slice(), v.as_slice(), &tau)
            };
            let lyapunov = |q: &DVector<f64>, v: &DVector<f64>| {
                let s = v - DVector::from_column_slice(&target);
                0.5 * s.dot(&(model.mass_matrix(q.as_slice()).unwrap() * &s))
            };
            let start = lyapunov(&q, &v);
            let h = 1e-4;
            for step in 1..=4000 {
                let k1 = (v.clone(), rate(&q, &v));
                let (q2, v2) = (&q + &k1.0 * (h / 2.0), &v + &k1.1 * (h / 2.0));
                let k2 = (v2.clone(), rate(&q2, &v2));
                let (q3, v3) = (&q + &k2.0 * (h / 2.0), &v + &k2.1 * (h / 2.0));
                let k3 = (v3.clone(), rate(&q3, &v3));
                let (q4, v4) = (&q + &k3.0 * h, &v + &k3.1 * h);
                let k4 = (v4.clone(), rate(&q4, &v4));
                q += (&k1.0 + &k2.0 * 2.0 + &k3.0 * 2.0 + &k4.0) * (h / 6.0);
                v += (&k1.1 + &k2.1 * 2.0 + &k3.1 * 2.0 + &k4.1) * (h / 6.0);
                if step % 500 == 0 {
                    let expected = start * (-2.0 * 8.0 * step as f64 * h).exp();
                    let now = lyapunov(&q, &v);
                    assert!(
                        (now - expected).abs() <= 1e-6 * start,
                        "t = {} s: V_s {now} against {expected}",
                        step as f64 * h
                    );
                }
            }
        }
    }

    #[test]
    fn integral_action_removes_the_velocity_bias_of_a_constant_torque_error() {
        // The exact model less a constant torque error d (a gravity error),
        // holding still (qdot_d = 0), RK4 over 3 s at 1e-3 s: without
        // integral action s settles at about (k M)^-1 d and the arm drifts;
        // with L = 5 /s the roots of s'' + k s' + k L s are -5 +- 5i, so s
        // falls as e^(-5 t) to ~1e-6 of its peak (e_q takes up the bias).
        // Along a moving reference M^-1 d changes and leaves a residual of
        // its rate over k L: a constant reference isolates the claim.
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let model = random_model(&mut rng, 4);
        let bias = DVector::from_vec(joints(&mut rng, 4, 2.0));
        let target = DVector::zeros(4);
        let rest = DVector::zeros(4);
        let settle = |gain: f64| {
            let law = ComputedTorque::new(model.clone(), 10.0).unwrap();
            let mut integral = IntegralReference::new(gain, 4).unwrap();
            let mut q = DVector::from_vec(joints(&mut ChaCha8Rng::seed_from_u64(14), 4, 1.0));
            let mut v = target.clone();
            integral.reset(q.as_slice());
            let rate = |q: &DVector<f64>, v: &DVector<f64>, integral: &IntegralReference| {
                let (v_r, a_r) = integral.shape(q.as_slice(), v.as_slice(), &target, &rest);
                let tau = law
                    .torques(q.as_slice(), v.as_slice(), v_r.as_slice(), a_r.as_slice())
                    .unwrap();
                forward(&model, q.as_slice(), v.as_slice(), &(tau - &bias))
            };
            let h = 1e-3;
            for _ in 0..3000 {
                // The reference's integral moves exactly with it (qdot_d
                // constant), so one Euler step of q_d per RK4 step is exact.
                let k1 = (v.clone(), rate(&q, &v, &integral));
                let (q2, v2) = (&q + &k1.0 * (h / 2.0), &v + &k1.1 * (h / 2.0));
                let mut half = integral.clone();
                half.advance(target.as_slice(), h / 2.0);
                let k2 = (v2.clone(), rate(&q2, &v2, &half));
                let (q3, v3) = (&q + &k2.0 * (h / 2.0), &v + &k2.1 * (h / 2.0));
                let k3 = (v3.clone(), rate(&q3, &v3, &half));
                let mut full = integral.clone();
                full.advance(target.as_slice(), h);
                let (q4, v4) = (&q + &k3.0 * h, &v + &k3.1 * h);
                let k4 = (v4.clone(), rate(&q4, &v4, &full));
                q += (&k1.0 + &k2.0 * 2.0 + &k3.0 * 2.0 + &k4.0) * (h / 6.0);
                v += (&k1.1 + &k2.1 * 2.0 + &k3.1 * 2.0 + &k4.1) * (h / 6.0);
                integral = full;
            }
            (&v - &target).amax()
        };
        let (without, with) = (settle(0.0), settle(5.0));
        assert!(
            without > 1e-3,
            "a bias stays without integral action: {without}"
        );
        assert!(with < 1e-3 * without, "{with} left of {without}");
    }

    #[test]
    fn with_integral_action_the_shaped_error_obeys_the_tracking_law_exactly() {
        // r = s + L e_q: with an exact model M r' + C r = -k M r at any state,
        // r' = qddot - qddot_d + L s (the identity the RK4 tests integrate).
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        for _ in 0..20 {
            let model = random_model(&mut rng, 5);
            let (k, l) = (12.0, 4.0);
            let law = ComputedTorque::new(model.clone(), k).unwrap();
            let mut integral = IntegralReference::new(l, 5).unwrap();
            let start = joints(&mut rng, 5, 2.0);
            integral.reset(&start);
            let (qdot_d, qddot_d) = (
                DVector::from_vec(joints(&mut rng, 5, 1.0)),
                DVector::from_vec(joints(&mut rng, 5, 1.0)),
            );
            // The reference moved on for 0.1 s; the arm is elsewhere.
            integral.advance(qdot_d.as_slice(), 0.1);
            let q = joints(&mut rng, 5, 2.0);
            let qdot = joints(&mut rng, 5, 1.0);
            let (v_r, a_r) = integral.shape(&q, &qdot, &qdot_d, &qddot_d);
            let tau = law
                .torques(&q, &qdot, v_r.as_slice(), a_r.as_slice())
                .unwrap();
            let qddot = forward(&model, &q, &qdot, &tau);
            let v = DVector::from_column_slice(&qdot);
            let s = &v - &qdot_d;
            let e_q = DVector::from_fn(5, |i, _| q[i] - start[i] - 0.1 * qdot_d[i]);
            let r = &s + &e_q * l;
            assert!((&r - (&v - &v_r)).amax() < 1e-12, "r = qdot - qdot_r");
            let r_rate = &qddot - &qddot_d + &s * l;
            let m = model.mass_matrix(&q).unwrap();
            let c = model.coriolis_matrix(&q, &qdot).unwrap();
            let residual = &m * &r_rate + &c * &r + &m * &r * k;
            assert!(residual.amax() < 1e-8 * (1.0 + tau.amax()), "{residual}");
        }
    }

    #[test]
    fn a_gain_that_is_not_positive_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let model = random_model(&mut rng, 2);
        for gain in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let error = ComputedTorque::new(model.clone(), gain).unwrap_err();
            assert!(error.to_string().contains("tracking gain"), "{error}");
        }
    }
}
