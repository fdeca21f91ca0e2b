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
    fn a_gain_that_is_not_positive_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let model = random_model(&mut rng, 2);
        for gain in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let error = ComputedTorque::new(model.clone(), gain).unwrap_err();
            assert!(error.to_string().contains("tracking gain"), "{error}");
        }
    }
}
