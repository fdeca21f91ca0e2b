//! The 2.5D error system of the paper: the errors (17), (21)-(24), the
//! interaction matrices (30)-(33), the bounding functions f (41) and rho (43),
//! and the open-loop dynamics (28)-(29).
//!
//! Conventions (DESIGN.md, "The paper, equation by equation"): `R` maps F*
//! coordinates to F coordinates, `e_w = log(R)`, and the camera twist
//! `(v_c, w_c)` is the velocity of the camera centre and the angular velocity,
//! both expressed in F. With these, (28)-(29) are exact (checked against
//! finite differences in `tests/open_loop.rs`).

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use servo_geometry::{log_rotation, skew};

/// Eq. (17): the rotation error `e_w = u theta = log(R)`, with `theta` in `[0, pi]`.
pub fn rotation_error(rotation: &Rotation3<f64>) -> Vector3<f64> {
    log_rotation(rotation)
}

/// Eqs. (21)-(24): `e_v = m_e - m_e* = [m_e1 - m_e1*, m_e2 - m_e2*, -ln(alpha_1)]`
/// from the current and desired normalized coordinates of the reference feature
/// and its depth ratio `alpha_1 = z_1* / z_1` (eq. 10).
pub fn translation_error(m: &Vector2<f64>, m_star: &Vector2<f64>, alpha: f64) -> Vector3<f64> {
    Vector3::new(m.x - m_star.x, m.y - m_star.y, -alpha.ln())
}

/// Eq. (30): `L_v(m_e1, m_e2)`.
pub fn l_v(m: &Vector2<f64>) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, -m.x, 0.0, 1.0, -m.y, 0.0, 0.0, 1.0)
}

/// The inverse of (30): `L_v^-1 = [[1, 0, m_e1], [0, 1, m_e2], [0, 0, 1]]` (det L_v = 1).
pub fn l_v_inverse(m: &Vector2<f64>) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, m.x, 0.0, 1.0, m.y, 0.0, 0.0, 1.0)
}

/// Eq. (31): `L_(v,w)(m_e1, m_e2)`.
pub fn l_vw(m: &Vector2<f64>) -> Matrix3<f64> {
    let (x, y) = (m.x, m.y);
    Matrix3::new(x * y, -1.0 - x * x, y, 1.0 + y * y, -x * y, -x, -y, x, 0.0)
}

/// Eqs. (32)-(33): `L_w = I - theta/2 [u]_x + (1 - sinc(theta) / sinc^2(theta/2)) [u]_x^2`,
/// written in `e_w = u theta` so that it stays exact at `theta = 0`:
/// `1 - sinc(theta)/sinc^2(theta/2) = 1 - (theta/2) cot(theta/2) = theta^2 c(theta)` with
/// `c = 1/12 + theta^2/720 + theta^4/30240 + ...`. This is the inverse left Jacobian of SO(3).
pub fn l_w(e_w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = e_w.norm();
    let k = skew(e_w);
    // c(theta) = (1 - (theta/2) cot(theta/2)) / theta^2; below 1e-3 the series
    // truncation error (theta^6 / 1.2e6) is under 1e-24.
    let c = if theta < 1e-3 {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        let half = 0.5 * theta;
        (1.0 - half * half.cos() / half.sin()) / (theta * theta)
    };
    Matrix3::identity() - 0.5 * k + c * k * k
}

/// Eq. (41) in its numerically stable form (DESIGN.md, "(39)-(42), the law"):
/// `f = 1 / (3 (t + sqrt(t^2 - 1)))` with `t = 1 + (m_e1^2 + m_e2^2) / 2`.
///
/// The printed `t/3 - sqrt(t^2 - 1)/3` is the same number but cancels
/// catastrophically for large `|m|`. `f` is exactly one third of the smallest
/// eigenvalue of `L_v L_v^T` (`t -+ sqrt(t^2 - 1)` and 1 are its eigenvalues),
/// so (46) holds.
pub fn f_bound(m: &Vector2<f64>) -> f64 {
    let half_s2 = 0.5 * m.norm_squared();
    let t = 1.0 + half_s2;
    // t^2 - 1 = (t - 1)(t + 1), without cancellation.
    1.0 / (3.0 * (t + (half_s2 * (t + 1.0)).sqrt()))
}

/// The largest eigenvalue of `L_v L_v^T`, `t + sqrt(t^2 - 1) = 1 / (3 f)`: the squared
/// spectral norm of `L_v` (used by the sampled-loop condition).
pub fn l_v_norm_squared(m: &Vector2<f64>) -> f64 {
    1.0 / (3.0 * f_bound(m))
}

/// Eq. (43): `rho = z_max sqrt(1 + m_e1^2 + m_e2^2) >= ||z_1* L_v^-1 L_(v,w)||` for any
/// `z_max >= z_1*`, because `L_v^-1 L_(v,w) = [m]_x` with `m = (m_e1, m_e2, 1)`
/// (DESIGN.md, "(39)-(42), the law").
pub fn rho(m: &Vector2<f64>, z_max: f64) -> f64 {
    z_max * (1.0 + m.norm_squared()).sqrt()
}

/// The camera-offset extension of (43) (DESIGN.md, "Beyond the paper, a camera offset"):
/// `rho' = z_max sqrt(1 + m_e1^2 + m_e2^2) + alpha_1 t_max` for a bound `t_max >= ||t_off||`.
///
/// Derivation: with the flange origin commanded, the camera centre moves with
/// `v_c = R_off^T R_0^T v_e + w_c x (R_off^T t_off)`, which adds
/// `alpha_1 L_v [R_off^T t_off]_x w_c` to `z_1* e_v'` in (44); in `V'` that term is
/// bounded by `k_w alpha_1 t_max ||L_v^T e_v|| ||e_w||`, which joins the cross term of
/// (57) with `rho` replaced by `rho + alpha_1 t_max`.
pub fn rho_prime(m: &Vector2<f64>, z_max: f64, alpha: f64, t_max: f64) -> f64 {
    rho(m, z_max) + alpha * t_max
}

/// Eqs. (28)-(29): the time derivatives `(e_w', e_v')` for a camera twist `(v_c, w_c)`
/// expressed in F, given the current errors, the reference feature's normalized
/// coordinates `m`, its depth ratio `alpha_1` and the desired depth `z_1*`.
pub fn open_loop_rates(
    e_w: &Vector3<f64>,
    m: &Vector2<f64>,
    alpha: f64,
    z1_star: f64,
    v_c: &Vector3<f64>,
    w_c: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let e_w_rate = -l_w(e_w) * w_c;
    let e_v_rate = (-alpha * l_v(m) * v_c) / z1_star + l_vw(m) * w_c;
    (e_w_rate, e_v_rate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SymmetricEigen;

    #[test]
    fn f_is_one_third_of_the_smallest_eigenvalue_of_lv_lvt() {
        for (x, y) in [
            (0.0, 0.0),
            (0.3, -0.2),
            (1.5, 2.0),
            (-40.0, 3.0),
            (1e3, -2e3),
        ] {
            let m = Vector2::new(x, y);
            let lv = l_v(&m);
            let eig = SymmetricEigen::new(lv * lv.transpose()).eigenvalues;
            let (min, max) = (eig.min(), eig.max());
            // Eigen-solver round-off is relative to the largest eigenvalue, so the
            // smallest one is compared through the determinant identity min * max = 1.
            assert!((3.0 * f_bound(&m) * max - 1.0).abs() < 1e-12, "m = {m:?}");
            assert!((l_v_norm_squared(&m) / max - 1.0).abs() < 1e-12);
            if max < 1e6 {
                assert!((3.0 * f_bound(&m) / min - 1.0).abs() < 1e-9, "m = {m:?}");
            }
        }
    }

    #[test]
    fn stable_f_matches_the_printed_form_where_that_is_accurate() {
        for (x, y) in [(0.0, 0.0), (0.3, -0.2), (1.0, 1.0)] {
            let s2: f64 = x * x + y * y;
            let printed = s2 / 6.0 + 1.0 / 3.0 - ((0.5 * s2 + 1.0).powi(2) - 1.0).sqrt() / 3.0;
            assert!((f_bound(&Vector2::new(x, y)) - printed).abs() < 1e-15);
        }
        // Where the printed form cancels, the stable one keeps full relative precision:
        // at |m|^2 = 2e8, f = 1/(3 (t + sqrt(t^2-1))) ~ 1 / (6 t).
        let m = Vector2::new(1e4, 1e4);
        let t = 1.0 + 1e8;
        assert!((f_bound(&m) * 6.0 * t - 1.0).abs() < 1e-8);
    }

    #[test]
    fn rho_bounds_the_coupling_and_lv_inverse_inverts() {
        for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-2.0, 5.0)] {
            let m = Vector2::new(x, y);
            let coupling = l_v_inverse(&m) * l_vw(&m);
            assert!((l_v_inverse(&m) * l_v(&m) - Matrix3::identity()).norm() < 1e-15);
            assert!((coupling - skew(&Vector3::new(x, y, 1.0))).norm() < 1e-14);
            let norm = coupling.singular_values().max();
            assert!((rho(&m, 1.0) - norm).abs() < 1e-12 * norm);
        }
    }

    #[test]
    fn l_w_leaves_e_w_invariant_eq_56() {
        for e in [
            Vector3::new(1e-9, 0.0, 0.0),
            Vector3::new(0.0005, -0.0003, 0.0002),
            Vector3::new(0.3, -1.2, 0.4),
            Vector3::new(2.0, 1.0, -1.5),
        ] {
            assert!((l_w(&e).transpose() * e - e).norm() < 1e-15 * (1.0 + e.norm()) * 4.0);
        }
        // Series and closed form agree at the switch.
        let e = Vector3::new(1e-3, 0.0, 0.0);
        let just_above = Vector3::new(1e-3 * (1.0 + 1e-12), 0.0, 0.0);
        assert!((l_w(&e) - l_w(&just_above)).norm() < 1e-12);
    }
}
