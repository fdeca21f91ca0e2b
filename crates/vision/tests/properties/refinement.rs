//! The 8-parameter refinement on noisy scenes (normalized coordinates): it never
//! increases the cost, ends stationary, and agrees with an independent optimiser.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{Matrix3, Vector2, Vector3};
use nalgebra_034 as na34;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_vision::synthetic::{add_noise, normalize, random_scene, SceneConfig};
use servo_vision::{estimate_homography, image_plane, refine, transfer, Method, View};

use crate::SCENES;

/// Residuals `pi(H s_i) - d_i` and their Jacobian with respect to the 9 entries
/// of `H` (row-major), written independently of the crate's parameterization.
pub fn residuals_and_jacobian(
    h: &Matrix3<f64>,
    src: &[Vector2<f64>],
    dst: &[Vector2<f64>],
) -> (Vec<f64>, Vec<[f64; 9]>) {
    let (mut r, mut j) = (Vec::new(), Vec::new());
    for (s, d) in src.iter().zip(dst) {
        let x = Vector3::new(s.x, s.y, 1.0);
        let q = h * x;
        let (u, v) = (q.x / q.z, q.y / q.z);
        r.push(u - d.x);
        r.push(v - d.y);
        let mut ju = [0.0; 9];
        let mut jv = [0.0; 9];
        for k in 0..3 {
            ju[k] = x[k] / q.z;
            ju[6 + k] = -u * x[k] / q.z;
            jv[3 + k] = x[k] / q.z;
            jv[6 + k] = -v * x[k] / q.z;
        }
        j.push(ju);
        j.push(jv);
    }
    (r, j)
}

/// `|J^T r| / (|J|_F |r|)` over the 9 entries of H: zero at a stationary point
/// (the scale direction has zero derivative, so 9 or 8 parameters give the same test).
fn relative_gradient(h: &Matrix3<f64>, src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> f64 {
    let (r, j) = residuals_and_jacobian(h, src, dst);
    let mut g = [0.0; 9];
    let mut jf = 0.0;
    for (ri, row) in r.iter().zip(&j) {
        for k in 0..9 {
            g[k] += row[k] * ri;
            jf += row[k] * row[k];
        }
    }
    let gn = g.iter().map(|x| x * x).sum::<f64>().sqrt();
    let rn = r.iter().map(|x| x * x).sum::<f64>().sqrt();
    gn / (jf.sqrt() * rn)
}

#[test]
fn test_jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
    let src = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
    let dst = image_plane(View::Current, &scene.current_normalized()).unwrap();
    let h = scene.motion().homography();
    let (r0, j) = residuals_and_jacobian(&h, &src, &dst);
    for k in 0..9 {
        let step = 1e-6;
        let mut hp = h;
        hp[(k / 3, k % 3)] += step;
        let mut hm = h;
        hm[(k / 3, k % 3)] -= step;
        let (rp, _) = residuals_and_jacobian(&hp, &src, &dst);
        let (rm, _) = residuals_and_jacobian(&hm, &src, &dst);
        for i in 0..r0.len() {
            let fd = (rp[i] - rm[i]) / (2.0 * step);
            // Central differences: truncation O(step^2) ~ 1e-12, round-off ~ 1e-16 / 1e-6.
            assert!(
                (fd - j[i][k]).abs() < 1e-8,
                "entry {k}, residual {i}: {fd} vs {}",
                j[i][k]
            );
        }
    }
}

/// The same problem for the `levenberg-marquardt` crate: 8 parameters, `h33 = 1`
/// in plain normalized coordinates (not the crate's Hartley gauge).
struct Independent {
    src: Vec<Vector2<f64>>,
    dst: Vec<Vector2<f64>>,
    p: na34::SVector<f64, 8>,
}

impl Independent {
    fn h(&self) -> Matrix3<f64> {
        let p = &self.p;
        Matrix3::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], 1.0)
    }
}

impl LeastSquaresProblem<f64, na34::Dyn, na34::U8> for Independent {
    type ResidualStorage = na34::storage::Owned<f64, na34::Dyn>;
    type JacobianStorage = na34::storage::Owned<f64, na34::Dyn, na34::U8>;
    type ParameterStorage = na34::storage::Owned<f64, na34::U8>;

    fn set_params(&mut self, p: &na34::SVector<f64, 8>) {
        self.p.copy_from(p);
    }
    fn params(&self) -> na34::SVector<f64, 8> {
        self.p
    }
    fn residuals(&self) -> Option<na34::DVector<f64>> {
        let (r, _) = residuals_and_jacobian(&self.h(), &self.src, &self.dst);
        Some(na34::DVector::from_vec(r))
    }
    fn jacobian(&self) -> Option<na34::OMatrix<f64, na34::Dyn, na34::U8>> {
        let (_, j) = residuals_and_jacobian(&self.h(), &self.src, &self.dst);
        Some(na34::OMatrix::<f64, na34::Dyn, na34::U8>::from_fn(
            j.len(),
            |i, k| j[i][k],
        ))
    }
}

fn noisy_normalized(
    rng: &mut ChaCha8Rng,
    points: usize,
    sigma_px: f64,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>, f64) {
    let scene = random_scene(rng, &SceneConfig::with_points(points));
    let desired = normalize(
        &scene.intrinsics,
        &add_noise(rng, &scene.desired_px, sigma_px),
    );
    let current = normalize(
        &scene.intrinsics,
        &add_noise(rng, &scene.current_px, sigma_px),
    );
    (
        image_plane(View::Desired, &desired).unwrap(),
        image_plane(View::Current, &current).unwrap(),
        scene.intrinsics.fx(),
    )
}

#[test]
fn refinement_lowers_the_cost_and_ends_stationary() {
    for (points, seed) in [(8usize, 41u64), (16, 42)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut worst = 0.0f64;
        for index in 0..SCENES {
            let (src, dst, _) = noisy_normalized(&mut rng, points, 1.0);
            let dlt = estimate_homography(&src, &dst, Method::Dlt).unwrap();
            let refined = refine(&dlt.matrix, &src, &dst);
            assert!(
                refined.cost <= refined.initial_cost,
                "scene {index}: cost rose"
            );
            // A seed far from the optimum (the exact fit of the first four points) too.
            let far = estimate_homography(&src[..4], &dst[..4], Method::Exact4).unwrap();
            let from_far = refine(&far.matrix, &src, &dst);
            assert!(
                from_far.cost <= from_far.initial_cost,
                "scene {index}: cost rose from the far seed"
            );
            let gradient = relative_gradient(&refined.matrix, &src, &dst);
            assert!(
                gradient <= 1e-9,
                "scene {index}: |J^T r| / (|J| |r|) = {gradient:e} after {} iterations",
                refined.iterations
            );
            worst = worst.max(gradient);
        }
        println!("{points} points: worst relative gradient {worst:.1e}");
    }
}

#[test]
fn refinement_matches_an_independent_levenberg_marquardt() {
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let mut worst_px = 0.0f64;
    for index in 0..SCENES {
        let (src, dst, focal) = noisy_normalized(&mut rng, 16, 1.0);
        let dlt = estimate_homography(&src, &dst, Method::Dlt).unwrap();
        let ours = refine(&dlt.matrix, &src, &dst).matrix;
        let seed = dlt.matrix / dlt.matrix[(2, 2)];
        let problem = Independent {
            src: src.clone(),
            dst: dst.clone(),
            p: na34::SVector::<f64, 8>::from_fn(|k, _| seed[(k / 3, k % 3)]),
        };
        let (solved, report) = LevenbergMarquardt::new().minimize(problem);
        assert!(
            report.termination.was_successful(),
            "scene {index}: {:?}",
            report.termination
        );
        let theirs = solved.h();
        // Compare where it matters: the predicted current points, in pixels.
        let gap_px = src
            .iter()
            .map(|s| (transfer(&ours, s) - transfer(&theirs, s)).norm() * focal)
            .fold(0.0, f64::max);
        assert!(
            gap_px <= 1e-6,
            "scene {index}: predictions differ by {gap_px:e} px"
        );
        worst_px = worst_px.max(gap_px);
    }
    println!("independent LM: largest prediction gap {worst_px:.1e} px");
}
