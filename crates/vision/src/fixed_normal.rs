//! The 6-parameter fit of `(R, x_h)` with the plane normal `n*` held fixed
//! (reprojection error of `H = R + x_h n*^T`, eq. 13, through the projection of
//! eqs. 3-4 and 9), its information matrix, the observability of the normal,
//! the residual gate that makes the fit survive outliers, and the running
//! estimate of a constant normal over frames (an information filter on `n*`).

use nalgebra::{
    Matrix2, Matrix4, Matrix6, Rotation3, SMatrix, SVector, Unit, Vector2, Vector3, Vector4,
    Vector6,
};

use crate::optimize::{levenberg_marquardt, LeastSquares, Stopping};
use crate::tracking::chi_square_quantile;
use crate::VisionError;

/// Iteration cap of [`fit_fixed_normal`]: from the previous frame the fit needs
/// 1-4; weakly observable 4-point scenes converge linearly and need tens (as the
/// homography refinement).
pub const MAX_FIT_ITERATIONS: usize = 100;

/// Fewest inliers the gated fit accepts: 6 parameters need 3 points, and a 4th
/// leaves residual degrees of freedom to judge a gate by.
pub const MIN_INLIERS: usize = 4;

/// The median of `|r|` for a 2D residual with i.i.d. `N(0, sigma^2)` coordinates
/// is `sigma sqrt(2 ln 2)` (Rayleigh distribution).
const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_515_474_7;

/// A leverage within this of 1 (`det(I - H_kk)` below it): the point's deleted
/// residual is not determined by the others.
const DETERMINED_LEVERAGE: f64 = 1e-9;

/// The result of [`fit_fixed_normal`].
#[derive(Debug, Clone, PartialEq)]
pub struct FixedNormalFit {
    /// The fitted `R`.
    pub rotation: Rotation3<f64>,
    /// The fitted `x_h`.
    pub x_h: Vector3<f64>,
    /// `sum_i |L (pi(H m_i*) - m_i)|^2` at the start.
    pub initial_cost: f64,
    /// The same at the end.
    pub cost: f64,
    /// Levenberg-Marquardt linearizations spent.
    pub iterations: usize,
    /// A stopping rule ended the fit (not the iteration cap, not a non-finite cost).
    pub converged: bool,
}

/// `(R, x_h)` with `n*` held fixed (6 parameters, update `R <- exp(w) R`,
/// `x_h <- x_h + dx`) minimising `sum_i |L (pi((R + x_h n*^T) m_i*) - m_i)|^2`,
/// with `L` the metric of the residuals (identity: normalized units;
/// [`crate::Intrinsics::pixel_metric`]: pixels). Points are image-plane coordinates
/// `(x/z, y/z)`. Never increases the cost; iterates to round-off (at most
/// [`MAX_FIT_ITERATIONS`] linearizations).
pub fn fit_fixed_normal(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> FixedNormalFit {
    let mut rows = Vec::with_capacity(desired.len());
    let mut problem = FixedNormal::new(desired, current, None, normal, metric, &mut rows);
    let result = levenberg_marquardt(
        &mut problem,
        (*rotation, *x_h),
        Stopping::to_round_off(MAX_FIT_ITERATIONS),
    );
    FixedNormalFit {
        rotation: result.state.0,
        x_h: result.state.1,
        initial_cost: result.initial_cost,
        cost: result.cost,
        iterations: result.iterations,
        converged: result.converged,
    }
}

/// `J^T J` of the fixed-normal fit at `(rotation, x_h)` (tangent order
/// `[w; dx]`): with residual noise of standard deviation `sigma` (in the units
/// of `metric`) per coordinate, the estimate's covariance is about
/// `sigma^2 (J^T J)^-1`.
pub fn fixed_normal_information(
    desired: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> Matrix6<f64> {
    let mut information = Upper6::default();
    for m in desired {
        let p = Projection::of(m, normal, rotation, x_h, metric);
        information.add(&p.jacobian());
    }
    information.to_matrix()
}

/// The standard error (rad, largest axis) of the plane normal that one frame
/// determines, with `(R, x_h)` free: `sigma / sqrt(lambda_min(S))` with `S` the
/// Schur complement of the `(R, x_h)` block in the 8x8 information `J^T J` of
/// `(w, dx, dn)` (`dn` in the tangent plane of `n*`), `sigma` the noise per
/// coordinate in the units of `metric`. The normal enters `H` only through
/// `x_h n*^T` (eq. 13), so this grows like `1 / |x_h|`, and is infinite at
/// `x_h = 0` (pure rotation) or with fewer than 4 points.
pub fn normal_standard_error(
    desired: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    standard_error_over(desired, None, normal, &(*rotation, *x_h), metric, sigma)
}

/// [`normal_standard_error`] over the points of `mask` only.
pub(crate) fn masked_normal_standard_error(
    desired: &[Vector2<f64>],
    mask: &[bool],
    normal: &Unit<Vector3<f64>>,
    state: &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    standard_error_over(desired, Some(mask), normal, state, metric, sigma)
}

/// [`normal_standard_error`] over the points of `mask` (all when `None`).
fn standard_error_over(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    normal: &Unit<Vector3<f64>>,
    (rotation, x_h): &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    sigma: f64,
) -> f64 {
    let (_, information) = frame_normal_information(desired, mask, normal, rotation, x_h, metric);
    information.map_or(f64::INFINITY, |s| standard_error(&s, sigma))
}

/// The gnomonic chart at `normal` and one frame's information on the normal
/// in it (the Schur complement of the 8x8 `J^T J` at `u = 0`, the motion
/// free), over the points of `mask`; `None` when the motion block is singular.
fn frame_normal_information(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    normal: &Unit<Vector3<f64>>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> (NormalChart, Option<Matrix2<f64>>) {
    let chart = NormalChart::at(normal);
    let information = free_normal_information(
        desired,
        mask,
        &chart,
        &(*rotation, *x_h, Vector2::zeros()),
        metric,
    );
    (chart, schur_complement(&information))
}

/// `sigma / sqrt(lambda_min(information))` (rad), infinite when not positive definite.
fn standard_error(information: &Matrix2<f64>, sigma: f64) -> f64 {
    let (a, b, c) = (
        information[(0, 0)],
        information[(0, 1)],
        information[(1, 1)],
    );
    let smallest = 0.5 * (a + c) - (0.25 * (a - c).powi(2) + b * b).sqrt();
    if smallest > 0.0 {
        sigma / smallest.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Settings of [`gated_fit`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct GateSettings {
    /// The noise scale (units of the metric): the floor of the robust scale.
    pub noise: f64,
    /// The gate in robust standard deviations.
    pub gate: f64,
    /// Iteration cap per fit.
    pub max_iterations: usize,
}

impl GateSettings {
    /// The fits' stopping rule: the Gauss-Newton decrement below `(0.01 noise)^2`,
    /// i.e. the remaining step is 1% of a standard deviation of the estimate (in
    /// the metric `J^T J / noise^2`).
    pub fn stopping(&self) -> Stopping {
        Stopping {
            max_iterations: self.max_iterations,
            decrement_tolerance: (0.01 * self.noise).powi(2),
        }
    }
}

/// A gated fit: the motion (the mask is in the caller's buffer).
#[derive(Debug, Clone)]
pub(crate) struct GatedFit {
    pub rotation: Rotation3<f64>,
    pub x_h: Vector3<f64>,
    /// Linearizations over all rounds.
    pub iterations: usize,
}

/// Caller-owned buffers of [`gated_fit`] (no allocation per frame once warm).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct GateWork {
    /// `d_i` of every point on return (and the median's workspace).
    pub distances: Vec<f64>,
    /// Every point's linearization at the last fit.
    rows: Vec<PointRow>,
}

/// The fixed-normal fit with a residual gate: fit the points of `inliers`
/// (all at the start), measure every point by its leave-one-out distance `d_k`
/// (below), and drop the inlier of largest `d_k` if `d_k > gate * s_(k)`, where
/// `s_(k)^2 = max(noise^2, (C - d_k^2) / (2 (n - 1) - 6))` is the residual
/// variance of the other `n - 1` inliers (`C` the fit's cost); re-admit every
/// rejected point with `d_j <= gate * s`, `s^2 = max(noise^2, C / (2 n - 6))`;
/// re-fit and repeat until the mask is stable (at most once per point). One
/// point per round: a gross outlier drags the fit, and the largest distance is
/// the most likely culprit. A point is dropped only while more than
/// [`MIN_INLIERS`] remain: with 4 points the 2 residual degrees of freedom are
/// shared by all four, so a bad point can be seen (a large cost) but not told
/// from the others.
///
/// Why leave-one-out, with the others' scale (the externally studentized
/// residual of regression diagnostics): a point's own residual is shrunk by its
/// leverage (with 8 points and 6 parameters to about `1 - 6/8 = 1/4` of its
/// displacement), and a gross outlier's pull inflates every other residual, so a
/// scale taken from the contaminated fit (the median of the residuals, as
/// before) hid 43% of 20 px outliers at 8 points. To first order (exactly for a
/// linear model), with `e_k` the point's residual, `J_k` its 2x6 Jacobian and
/// `H_kk = J_k (J^T J)^-1 J_k^T` its block of the hat matrix over the inliers,
/// the point's prediction error by the fit of the others is `(I - H_kk)^-1 e_k`
/// with covariance `sigma^2 (I - H_kk)^-1`, so `d_k^2 = e_k^T (I - H_kk)^-1 e_k`
/// is `sigma^2 chi-square(2)`, and deleting the point lowers the cost by exactly
/// `d_k^2` (the Sherman-Morrison-Woodbury downdate of `J^T J` by `J_k^T J_k`).
/// With the scale floored at the configured noise, an inlier is dropped
/// with probability at most `exp(-gate^2 / 2)` (per round) whenever the
/// configured noise is not below the real one. A rejected point is not in the
/// fit: its error has covariance `sigma^2 (I + H_kk)`, `d_k^2 = e_k^T (I + H_kk)^-1 e_k`.
///
/// Cost: no pass over the points beyond the fit's own. The fit stops at a
/// linearization ([`GateSettings::stopping`]), whose rows `(e_k, J_k)` of every
/// point and `J^T J` of the inliers it keeps; one Cholesky factor `L L^T = J^T J`
/// then gives each `H_kk = Z^T Z` with `Z = L^-1 J_k^T` (two triangular solves
/// of size 6 per point).
///
/// `inliers` and `work` are caller-owned buffers (no allocation per frame);
/// on return `inliers` holds the mask and `work.distances` the `d_i` of every
/// point (empty when there are at most [`MIN_INLIERS`] points: then no point
/// can go, and none is measured).
#[allow(clippy::too_many_arguments)]
pub(crate) fn gated_fit(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    normal: &Unit<Vector3<f64>>,
    start: (Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
    settings: &GateSettings,
    inliers: &mut Vec<bool>,
    work: &mut GateWork,
) -> Result<GatedFit, VisionError> {
    let count = desired.len();
    inliers.clear();
    inliers.resize(count, true);
    let stopping = settings.stopping();
    let noise2 = settings.noise.powi(2);
    let gate2 = settings.gate.powi(2);
    let mut state = start;
    let mut iterations = 0;
    for _ in 0..=count {
        let GateWork { distances, rows } = &mut *work;
        let mut problem =
            FixedNormal::new(desired, current, Some(&inliers[..]), normal, metric, rows);
        let fit = levenberg_marquardt(&mut problem, state, stopping);
        iterations += fit.iterations;
        if !fit.converged || !fit.cost.is_finite() {
            return Err(VisionError::FitDidNotConverge {
                iterations: fit.iterations,
                cost: fit.cost,
            });
        }
        state = fit.state;
        let kept = inliers.iter().filter(|&&inlier| inlier).count();
        if kept == count && kept <= MIN_INLIERS {
            // Every point is in and none may go: the mask cannot change, and
            // the distances are not needed.
            distances.clear();
            return Ok(GatedFit {
                rotation: state.0,
                x_h: state.1,
                iterations,
            });
        }
        // The rows at the final state (the driver stops at a linearization
        // except after a rejected round-off step).
        let information = problem.information_at(&state);
        let cholesky = Cholesky6::of(&information);
        leave_one_out(problem.rows, problem.inliers, cholesky.as_ref(), distances);
        // The robust scale: the median leave-one-out distance of the inliers
        // (Rayleigh under the noise); it resists several outliers where the
        // variance of the others does not, and that variance resists the pull of
        // one gross outlier on few points, where the median does not. It is
        // needed only where the residual variance exceeds the noise floor.
        let freedom = (2 * kept).saturating_sub(6);
        let robust2 = if freedom > 0 && fit.cost > noise2 * freedom.saturating_sub(2).max(1) as f64
        {
            for k in 0..count {
                if inliers[k] {
                    distances.push(distances[k]);
                }
            }
            let robust = median(&mut distances[count..]) / RAYLEIGH_MEDIAN;
            distances.truncate(count);
            robust * robust
        } else {
            noise2
        };
        // The residual variance of the inliers, floored at the configured noise.
        let variance = |cost: f64, points: usize| {
            let freedom = (2 * points).saturating_sub(6);
            if freedom > 0 {
                noise2.max(robust2.min(cost / freedom as f64))
            } else {
                noise2
            }
        };
        // Deleting the worst inlier lowers the cost by d_k^2 (exactly, for a
        // linear model): the scale it is judged by is that of the others.
        let worst = (0..count)
            .filter(|&k| inliers[k])
            .max_by(|&a, &b| distances[a].total_cmp(&distances[b]))
            .filter(|&k| {
                let d2 = distances[k].powi(2);
                kept > MIN_INLIERS && d2 > gate2 * variance((fit.cost - d2).max(0.0), kept - 1)
            });
        // Two outliers mask each other on few points (each inflates the scale the
        // other is judged by): when no single point goes but the cost is
        // implausible at the gate's own tail, the pair whose deletion lowers the
        // cost most, each of its points judged as above by the other n - 2.
        // (The quantile, a bisection, only past the mean plus two standard
        // deviations of the chi-square, which it always exceeds at this tail.)
        let statistic = fit.cost / noise2;
        let pair = if worst.is_none()
            && kept > MIN_INLIERS + 2
            && statistic > freedom as f64 + 2.0 * (2.0 * freedom as f64).sqrt()
            && statistic > chi_square_quantile(freedom, (-0.5 * gate2).exp())
        {
            cholesky
                .as_ref()
                .and_then(|c| best_pair(problem.rows, problem.inliers, c))
                .filter(|pair| {
                    let scale2 = variance((fit.cost - pair.reduction).max(0.0), kept - 2);
                    pair.distances2.iter().all(|&d2| d2 > gate2 * scale2)
                })
        } else {
            None
        };
        let scale2 = variance(fit.cost, kept);
        let mut changed = false;
        for k in 0..count {
            if !inliers[k] && distances[k].powi(2) <= gate2 * scale2 {
                inliers[k] = true;
                changed = true;
            }
        }
        for k in worst
            .into_iter()
            .chain(pair.into_iter().flat_map(|p| p.points))
        {
            inliers[k] = false;
            changed = true;
        }
        if !changed {
            return Ok(GatedFit {
                rotation: state.0,
                x_h: state.1,
                iterations,
            });
        }
        let kept = inliers.iter().filter(|&&inlier| inlier).count();
        if kept < MIN_INLIERS {
            return Err(VisionError::TooFewInliers {
                best: kept,
                required: MIN_INLIERS,
            });
        }
    }
    // Each round changes the mask; a mask still moving after one round per
    // point is cycling, and the last converged fit stands.
    Ok(GatedFit {
        rotation: state.0,
        x_h: state.1,
        iterations,
    })
}

/// `sum |L r_i|^2` over the points of `mask` at a motion.
pub(crate) fn masked_cost(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    mask: &[bool],
    normal: &Unit<Vector3<f64>>,
    state: &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
) -> f64 {
    data_cost(
        desired,
        current,
        Some(mask),
        &normal.into_inner(),
        state,
        metric,
    )
}

/// `sum |L r_i|^2` over the points of `mask` (all when `None`).
fn data_cost(
    desired: &[Vector2<f64>],
    current: &[Vector2<f64>],
    mask: Option<&[bool]>,
    normal: &Vector3<f64>,
    (rotation, x_h): &(Rotation3<f64>, Vector3<f64>),
    metric: &Matrix2<f64>,
) -> f64 {
    let h = rotation.matrix() + x_h * normal.transpose();
    let mut cost = 0.0;
    for (k, (s, d)) in desired.iter().zip(current).enumerate() {
        if mask.is_none_or(|mask| mask[k]) {
            let q = h * Vector3::new(s.x, s.y, 1.0);
            let r = metric * Vector2::new(q.x / q.z - d.x, q.y / q.z - d.y);
            cost += r.norm_squared();
        }
    }
    if cost.is_finite() {
        cost
    } else {
        f64::INFINITY
    }
}

/// The median of a non-empty list (reorders it).
fn median(values: &mut [f64]) -> f64 {
    let (length, middle) = (values.len(), values.len() / 2);
    let (lower, upper, _) = values.select_nth_unstable_by(middle, f64::total_cmp);
    let upper = *upper;
    if length % 2 == 1 {
        upper
    } else {
        let lower = lower.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    }
}

/// One desired point through `H = R + x_h n*^T` and the projection.
#[derive(Debug, Clone, Copy)]
struct Projection {
    /// `L pi(H m*)`.
    predicted: Vector2<f64>,
    /// The rows of `L d pi / d q` at `q = H m*`.
    metric_d_pi: [Vector3<f64>; 2],
    /// `R m*`.
    rotated: Vector3<f64>,
    /// `m*` (third component 1).
    point: Vector3<f64>,
    /// `n*^T m*`.
    depth: f64,
}

impl Projection {
    #[inline]
    fn of(
        m_star: &Vector2<f64>,
        normal: &Vector3<f64>,
        rotation: &Rotation3<f64>,
        x_h: &Vector3<f64>,
        metric: &Matrix2<f64>,
    ) -> Self {
        let point = Vector3::new(m_star.x, m_star.y, 1.0);
        let rotated = rotation * point;
        let depth = normal.dot(&point);
        let q = rotated + x_h * depth;
        let w = 1.0 / q.z;
        let (u, v) = (q.x * w, q.y * w);
        // d pi / d q = [w, 0, -u w; 0, w, -v w], then the metric's rows.
        let (du, dv) = (Vector3::new(w, 0.0, -u * w), Vector3::new(0.0, w, -v * w));
        Self {
            predicted: metric * Vector2::new(u, v),
            metric_d_pi: [
                du * metric[(0, 0)] + dv * metric[(0, 1)],
                du * metric[(1, 0)] + dv * metric[(1, 1)],
            ],
            rotated,
            point,
            depth,
        }
    }

    /// `d (L pi(H m*)) / d [w; dx]`, by rows: `d q / d w = -[R m*]_x` (left
    /// perturbation), so row `i` is `(R m* x a_i, (n . m*) a_i)` with `a_i` the
    /// `i`-th row of `L d pi / d q`.
    #[inline]
    fn jacobian(&self) -> [Vector6<f64>; 2] {
        self.metric_d_pi.map(|a| {
            let w = self.rotated.cross(&a);
            let x = a * self.depth;
            Vector6::new(w.x, w.y, w.z, x.x, x.y, x.z)
        })
    }
}

/// The prediction `L pi(H m*)` of one desired point and its Jacobian with respect to `[w; dx]`.
#[cfg(test)]
fn fixed_normal_point(
    m_star: &Vector2<f64>,
    normal: &Vector3<f64>,
    rotation: &Rotation3<f64>,
    x_h: &Vector3<f64>,
    metric: &Matrix2<f64>,
) -> (Vector2<f64>, SMatrix<f64, 2, 6>) {
    let p = Projection::of(m_star, normal, rotation, x_h, metric);
    let [j0, j1] = p.jacobian();
    (
        p.predicted,
        SMatrix::<f64, 2, 6>::from_rows(&[j0.transpose(), j1.transpose()]),
    )
}

/// One point's linearization: `e = L (pi(H m*) - m)` and the rows of `d e / d [w; dx]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PointRow {
    residual: Vector2<f64>,
    jacobian: [Vector6<f64>; 2],
}

/// The upper triangle of a symmetric `N x N` sum of outer products of pairs
/// of rows (the accumulation is the fits' inner loop: 21 entries, not 36, at 6).
#[derive(Debug, Clone, Copy)]
struct Upper<const N: usize>([[f64; N]; N]);

impl<const N: usize> Default for Upper<N> {
    fn default() -> Self {
        Self([[0.0; N]; N])
    }
}

impl<const N: usize> Upper<N> {
    #[inline]
    fn add(&mut self, rows: &[SVector<f64, N>; 2]) {
        let [a, b] = rows;
        for i in 0..N {
            for j in i..N {
                self.0[i][j] += a[i] * a[j] + b[i] * b[j];
            }
        }
    }

    fn to_matrix(self) -> SMatrix<f64, N, N> {
        SMatrix::<f64, N, N>::from_fn(|i, j| if i <= j { self.0[i][j] } else { self.0[j][i] })
    }
}

/// The 6x6 case.
type Upper6 = Upper<6>;

/// The lower Cholesky factor of a symmetric positive definite 6x6 matrix, for
/// the per-point solves of the gate (plain loops: the generic solver's
/// overhead dominated the gate at this size).
#[derive(Debug, Clone, Copy)]
struct Cholesky6([[f64; 6]; 6]);

impl Cholesky6 {
    fn of(a: &Matrix6<f64>) -> Option<Self> {
        let mut l = [[0.0f64; 6]; 6];
        for i in 0..6 {
            for j in 0..=i {
                let s = a[(i, j)]
                    - l[i][..j]
                        .iter()
                        .zip(&l[j][..j])
                        .map(|(x, y)| x * y)
                        .sum::<f64>();
                if i == j {
                    if !(s > 0.0) {
                        return None;
                    }
                    l[i][i] = s.sqrt();
                } else {
                    l[i][j] = s / l[j][j];
                }
            }
        }
        Some(Self(l))
    }

    /// `L^-1 b`.
    #[inline]
    fn forward(&self, b: &Vector6<f64>) -> Vector6<f64> {
        let l = &self.0;
        let mut z = Vector6::zeros();
        for i in 0..6 {
            let mut s = b[i];
            for k in 0..i {
                s -= l[i][k] * z[k];
            }
            z[i] = s / l[i][i];
        }
        z
    }

    /// `Z = L^-1 J_k^T` by columns: then `J_k (J^T J)^-1 J_l^T = Z_k^T Z_l`.
    #[inline]
    fn whiten(&self, jacobian: &[Vector6<f64>; 2]) -> [Vector6<f64>; 2] {
        jacobian.map(|row| self.forward(&row))
    }
}

/// `Z_a^T Z_b` (2x2).
#[inline]
fn cross_block(a: &[Vector6<f64>; 2], b: &[Vector6<f64>; 2]) -> Matrix2<f64> {
    Matrix2::new(
        a[0].dot(&b[0]),
        a[0].dot(&b[1]),
        a[1].dot(&b[0]),
        a[1].dot(&b[1]),
    )
}

/// The leave-one-out distance of every point into `out` (see [`gated_fit`]):
/// `sqrt(e_k^T (I -+ H_kk)^-1 e_k)`, `-` for the points of the fit, `+` for the
/// others. A point the fit cannot do without (`I - H_kk` singular: leverage 1),
/// or any point when `J^T J` is singular, gets its own residual's length.
fn leave_one_out(
    rows: &[PointRow],
    inliers: Option<&[bool]>,
    cholesky: Option<&Cholesky6>,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.extend(rows.iter().enumerate().map(|(k, row)| {
        let e = row.residual;
        let distance = cholesky.and_then(|c| {
            let z = c.whiten(&row.jacobian);
            let hat = cross_block(&z, &z);
            let sign = if inliers.is_none_or(|mask| mask[k]) {
                -1.0
            } else {
                1.0
            };
            let (a, b, d) = (
                1.0 + sign * hat[(0, 0)],
                sign * hat[(0, 1)],
                1.0 + sign * hat[(1, 1)],
            );
            let determinant = a * d - b * b;
            (determinant > DETERMINED_LEVERAGE).then(|| {
                ((d * e.x * e.x - 2.0 * b * e.x * e.y + a * e.y * e.y) / determinant)
                    .max(0.0)
                    .sqrt()
            })
        });
        distance.unwrap_or_else(|| e.norm())
    }));
}

/// The pair of inliers whose deletion lowers the cost most (see [`gated_fit`]).
#[derive(Debug, Clone, Copy)]
struct Pair {
    points: [usize; 2],
    /// `e_S^T (I - H_SS)^-1 e_S`, the cost the deletion removes (first order).
    reduction: f64,
    /// Each point's `d^2` against the fit of the other `n - 2`:
    /// `u_j^T [(I - H_SS)^-1]_jj^-1 u_j` with `u = (I - H_SS)^-1 e_S`.
    distances2: [f64; 2],
}

/// Leave-two-out over every pair of inliers (only on the rare frames where
/// the cost is implausible: it allocates and costs `O(n^2)` 4x4 solves).
fn best_pair(rows: &[PointRow], inliers: Option<&[bool]>, cholesky: &Cholesky6) -> Option<Pair> {
    let points: Vec<(usize, Vector2<f64>, [Vector6<f64>; 2])> = rows
        .iter()
        .enumerate()
        .filter(|(k, _)| inliers.is_none_or(|mask| mask[*k]))
        .map(|(k, row)| (k, row.residual, cholesky.whiten(&row.jacobian)))
        .collect();
    let mut best: Option<Pair> = None;
    for a in 0..points.len() {
        for b in a + 1..points.len() {
            let (ka, ea, za) = &points[a];
            let (kb, eb, zb) = &points[b];
            let mut block = Matrix4::identity();
            for (r, zr) in [(0, za), (2, zb)] {
                for (c, zc) in [(0, za), (2, zb)] {
                    let mut view = block.fixed_view_mut::<2, 2>(r, c);
                    view -= cross_block(zr, zc);
                }
            }
            let Some(inverse) = block.try_inverse() else {
                continue;
            };
            let e = Vector4::new(ea.x, ea.y, eb.x, eb.y);
            let u = inverse * e;
            let reduction = e.dot(&u);
            if best.is_some_and(|p| p.reduction >= reduction) || !(reduction >= 0.0) {
                continue;
            }
            let distance2 = |at: usize| {
                let v = u.fixed_rows::<2>(at).into_owned();
                inverse
                    .fixed_view::<2, 2>(at, at)
                    .into_owned()
                    .try_inverse()
                    .map_or(0.0, |w| v.dot(&(w * v)))
            };
            best = Some(Pair {
                points: [*ka, *kb],
                reduction,
                distances2: [distance2(0), distance2(2)],
            });
        }
    }
    best
}

/// `(R, x_h)`.
type MotionState = (Rotation3<f64>, Vector3<f64>);

/// The fixed-normal problem; each linearization keeps every point's row (the
/// gate's input) and `J^T J` of the participating points.
struct FixedNormal<'a> {
    desired: &'a [Vector2<f64>],
    current: &'a [Vector2<f64>],
    /// The points that take part (all when `None`).
    inliers: Option<&'a [bool]>,
    normal: Vector3<f64>,
    metric: Matrix2<f64>,
    rows: &'a mut Vec<PointRow>,
    /// The state of the last linearization, and its `J^T J`.
    linearized: Option<(MotionState, Matrix6<f64>)>,
}

impl<'a> FixedNormal<'a> {
    fn new(
        desired: &'a [Vector2<f64>],
        current: &'a [Vector2<f64>],
        inliers: Option<&'a [bool]>,
        normal: &Unit<Vector3<f64>>,
        metric: &Matrix2<f64>,
        rows: &'a mut Vec<PointRow>,
    ) -> Self {
        Self {
            desired,
            current,
            inliers,
            normal: normal.into_inner(),
            metric: *metric,
            rows,
            linearized: None,
        }
    }

    /// `J^T J` at `state`, the rows holding that linearization.
    fn information_at(&mut self, state: &(Rotation3<f64>, Vector3<f64>)) -> Matrix6<f64> {
        match &self.linearized {
            Some((at, information)) if at == state => *information,
            _ => self.linearize(state).1,
        }
    }
}

impl LeastSquares<6> for FixedNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>);

    fn cost(&self, state: &Self::State) -> f64 {
        data_cost(
            self.desired,
            self.current,
            self.inliers,
            &self.normal,
            state,
            &self.metric,
        )
    }

    fn linearize(&mut self, state: &Self::State) -> (f64, Matrix6<f64>, SVector<f64, 6>) {
        let (rotation, x_h) = state;
        let (mut cost, mut jtj, mut jtr) = (0.0, Upper6::default(), Vector6::zeros());
        self.rows.clear();
        for (k, (s, d)) in self.desired.iter().zip(self.current).enumerate() {
            let p = Projection::of(s, &self.normal, rotation, x_h, &self.metric);
            let row = PointRow {
                residual: p.predicted - self.metric * d,
                jacobian: p.jacobian(),
            };
            if self.inliers.is_none_or(|mask| mask[k]) {
                let r = row.residual;
                cost += r.norm_squared();
                jtj.add(&row.jacobian);
                jtr += row.jacobian[0] * r.x + row.jacobian[1] * r.y;
            }
            self.rows.push(row);
        }
        let jtj = jtj.to_matrix();
        self.linearized = Some((*state, jtj));
        (cost, jtj, jtr)
    }

    fn retract(&self, (rotation, x_h): &Self::State, delta: &SVector<f64, 6>) -> Self::State {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let dx = Vector3::new(delta[3], delta[4], delta[5]);
        (Rotation3::new(w) * rotation, x_h + dx)
    }
}

/// Gnomonic coordinates `u` on the sphere of normals around a reference `n_0`:
/// `n(u) = (n_0 + u_1 b_1 + u_2 b_2) / |n_0 + u_1 b_1 + u_2 b_2|` with `b_1, b_2`
/// an orthonormal basis of the tangent plane at `n_0` (`|u| = tan` of the angle
/// to `n_0`: one chart covers every normal the cone admits).
#[derive(Debug, Clone, PartialEq)]
struct NormalChart {
    reference: Vector3<f64>,
    basis: [Vector3<f64>; 2],
}

impl NormalChart {
    fn at(normal: &Unit<Vector3<f64>>) -> Self {
        let n = normal.into_inner();
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let b1 = n.cross(&helper).normalize();
        let b2 = n.cross(&b1);
        Self {
            reference: n,
            basis: [b1, b2],
        }
    }

    /// `n(u)` and `d n / d u_j` (`(I - n n^T) b_j / |n_0 + B u|`).
    fn normal_and_tangents(&self, u: &Vector2<f64>) -> (Vector3<f64>, [Vector3<f64>; 2]) {
        let v = self.reference + self.basis[0] * u.x + self.basis[1] * u.y;
        let length = v.norm();
        let n = v / length;
        let tangent = |b: &Vector3<f64>| (b - n * n.dot(b)) / length;
        (n, [tangent(&self.basis[0]), tangent(&self.basis[1])])
    }

    fn normal(&self, u: &Vector2<f64>) -> Unit<Vector3<f64>> {
        Unit::new_normalize(self.reference + self.basis[0] * u.x + self.basis[1] * u.y)
    }
}

/// The 8x8 `J^T J` of `(w, dx, u)` at a state, over the points of `mask` (all when `None`).
fn free_normal_information(
    desired: &[Vector2<f64>],
    mask: Option<&[bool]>,
    chart: &NormalChart,
    (rotation, x_h, u): &(Rotation3<f64>, Vector3<f64>, Vector2<f64>),
    metric: &Matrix2<f64>,
) -> SMatrix<f64, 8, 8> {
    let (n, tangents) = chart.normal_and_tangents(u);
    let mut information = Upper::<8>::default();
    for (k, m_star) in desired.iter().enumerate() {
        if mask.is_none_or(|mask| mask[k]) {
            let p = Projection::of(m_star, &n, rotation, x_h, metric);
            information.add(&free_normal_rows(&p, x_h, &tangents));
        }
    }
    information.to_matrix()
}

/// The rows of `d e / d (w, dx, u)` of one point: the fixed-normal Jacobian and
/// `d q / d u_j = x_h (m*^T t_j)` (the normal only enters through `x_h n*^T`).
#[inline]
fn free_normal_rows(
    p: &Projection,
    x_h: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
) -> [SVector<f64, 8>; 2] {
    let [j0, j1] = p.jacobian();
    let along = [p.point.dot(&tangents[0]), p.point.dot(&tangents[1])];
    let row = |j: Vector6<f64>, a: &Vector3<f64>| {
        let pull = a.dot(x_h);
        SVector::<f64, 8>::from_fn(|i, _| match i {
            i if i < 6 => j[i],
            _ => pull * along[i - 6],
        })
    };
    [row(j0, &p.metric_d_pi[0]), row(j1, &p.metric_d_pi[1])]
}

/// The Schur complement of the `(w, dx)` block: the information on `u` with the
/// motion free. `None` when the motion block is singular.
fn schur_complement(information: &SMatrix<f64, 8, 8>) -> Option<Matrix2<f64>> {
    let motion = information.fixed_view::<6, 6>(0, 0).into_owned();
    let cross = information.fixed_view::<6, 2>(0, 6).into_owned();
    let normal = information.fixed_view::<2, 2>(6, 6).into_owned();
    let cholesky = motion.cholesky()?;
    let schur = normal - cross.transpose() * cholesky.solve(&cross);
    Some(0.5 * (schur + schur.transpose()))
}

/// What the frames seen so far say about one branch's constant normal `n*`: a
/// Gaussian in the gnomonic chart around the branch's first-frame normal, with
/// mean `u` and information `Lambda` (cost units, px^2 per unit of `u`: the
/// quadratic approximation of those frames' cost as a function of `n*` with each
/// frame's motion re-fitted).
///
/// The recursion is an information filter on a constant: frame `k` is fitted in
/// the 8 parameters `(w, dx, u)` with the belief as a Gaussian prior on `u`,
/// minimising `C_k(R, x_h, n(u)) + (u - u_(k-1))^T Lambda_(k-1) (u - u_(k-1))`,
/// and `Lambda_k = Lambda_(k-1) + S_k` with `S_k` the Schur complement of the
/// frame's 8x8 `J^T J` at the optimum. For a linear model this is exactly the
/// batch fit of one normal over all frames (each with its own motion); here it
/// is its Gauss-Newton approximation, relinearized every frame (an iterated
/// extended information filter).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NormalBelief {
    chart: NormalChart,
    mean: Vector2<f64>,
    information: Matrix2<f64>,
}

/// A motion with its normal, as the belief updates it.
pub(crate) type FreeState = (Rotation3<f64>, Vector3<f64>, Unit<Vector3<f64>>);

impl NormalBelief {
    /// The belief of one frame, decomposed freely: centred on its normal, with
    /// the frame's information (the inlier points `desired`).
    pub fn from_frame(
        desired: &[Vector2<f64>],
        normal: &Unit<Vector3<f64>>,
        rotation: &Rotation3<f64>,
        x_h: &Vector3<f64>,
        metric: &Matrix2<f64>,
    ) -> Self {
        let (chart, information) =
            frame_normal_information(desired, None, normal, rotation, x_h, metric);
        Self {
            chart,
            mean: Vector2::zeros(),
            information: information.unwrap_or_else(Matrix2::zeros),
        }
    }

    /// The running estimate of `n*`.
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.chart.normal(&self.mean)
    }

    /// The standard error of the running estimate (rad, largest axis), for
    /// noise `sigma` per coordinate in the units of the metric.
    pub fn standard_error(&self, sigma: f64) -> f64 {
        standard_error(&self.information, sigma)
    }

    /// The belief after one more frame: the 8-parameter fit of `(R, x_h, n*)` on
    /// the points of `mask` with this belief as the prior on `n*`, from a start
    /// whose normal is this belief's estimate. `None` if the fit does not converge.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &self,
        desired: &[Vector2<f64>],
        current: &[Vector2<f64>],
        mask: &[bool],
        start: (Rotation3<f64>, Vector3<f64>),
        metric: &Matrix2<f64>,
        stopping: Stopping,
    ) -> Option<(FreeState, NormalBelief, usize)> {
        let mut problem = FreeNormal {
            desired,
            current,
            mask,
            metric: *metric,
            belief: self,
        };
        let result = levenberg_marquardt(&mut problem, (start.0, start.1, self.mean), stopping);
        if !result.converged || !result.cost.is_finite() {
            return None;
        }
        let information =
            free_normal_information(desired, Some(mask), &self.chart, &result.state, metric);
        let belief = NormalBelief {
            chart: self.chart.clone(),
            mean: result.state.2,
            information: self.information + schur_complement(&information)?,
        };
        let (rotation, x_h, _) = result.state;
        Some(((rotation, x_h, belief.normal()), belief, result.iterations))
    }
}

/// The 8-parameter problem of [`NormalBelief::update`].
struct FreeNormal<'a> {
    desired: &'a [Vector2<f64>],
    current: &'a [Vector2<f64>],
    mask: &'a [bool],
    metric: Matrix2<f64>,
    belief: &'a NormalBelief,
}

impl FreeNormal<'_> {
    fn prior_cost(&self, u: &Vector2<f64>) -> f64 {
        let d = u - self.belief.mean;
        d.dot(&(self.belief.information * d))
    }
}

impl LeastSquares<8> for FreeNormal<'_> {
    type State = (Rotation3<f64>, Vector3<f64>, Vector2<f64>);

    fn cost(&self, (rotation, x_h, u): &Self::State) -> f64 {
        let n = self.belief.chart.normal(u).into_inner();
        data_cost(
            self.desired,
            self.current,
            Some(self.mask),
            &n,
            &(*rotation, *x_h),
            &self.metric,
        ) + self.prior_cost(u)
    }

    fn linearize(
        &mut self,
        (rotation, x_h, u): &Self::State,
    ) -> (f64, SMatrix<f64, 8, 8>, SVector<f64, 8>) {
        let (n, tangents) = self.belief.chart.normal_and_tangents(u);
        let mut cost = self.prior_cost(u);
        let mut upper = Upper::<8>::default();
        let mut jtr = SVector::<f64, 8>::zeros();
        for (k, (s, d)) in self.desired.iter().zip(self.current).enumerate() {
            if self.mask[k] {
                let p = Projection::of(s, &n, rotation, x_h, &self.metric);
                let r = p.predicted - self.metric * d;
                cost += r.norm_squared();
                let rows = free_normal_rows(&p, x_h, &tangents);
                upper.add(&rows);
                jtr += rows[0] * r.x + rows[1] * r.y;
            }
        }
        let mut jtj = upper.to_matrix();
        let lambda = self.belief.information;
        let offset = lambda * (u - self.belief.mean);
        let mut block = jtj.fixed_view_mut::<2, 2>(6, 6);
        block += lambda;
        let mut tail = jtr.fixed_rows_mut::<2>(6);
        tail += offset;
        (cost, jtj, jtr)
    }

    fn retract(&self, (rotation, x_h, u): &Self::State, delta: &SVector<f64, 8>) -> Self::State {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let dx = Vector3::new(delta[3], delta[4], delta[5]);
        (
            Rotation3::new(w) * rotation,
            x_h + dx,
            u + Vector2::new(delta[6], delta[7]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{random_scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn jacobian_matches_finite_differences_on_the_manifold() {
        let mut rng = ChaCha8Rng::seed_from_u64(80);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(6));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let (rotation, x_h, normal) = (scene.rotation, scene.x_h(), scene.normal.into_inner());
        let step = 1e-7;
        for m in &desired {
            let (_, jacobian) = fixed_normal_point(m, &normal, &rotation, &x_h, &metric);
            for k in 0..6 {
                let mut delta = SVector::<f64, 6>::zeros();
                delta[k] = step;
                let moved = |d: SVector<f64, 6>| {
                    let w = Vector3::new(d[0], d[1], d[2]);
                    let dx = Vector3::new(d[3], d[4], d[5]);
                    fixed_normal_point(
                        m,
                        &normal,
                        &(Rotation3::new(w) * rotation),
                        &(x_h + dx),
                        &metric,
                    )
                    .0
                };
                let fd = (moved(delta) - moved(-delta)) / (2.0 * step);
                // Pixels ~1e3 per unit: truncation ~1e3 * step^2, round-off ~1e3 * 1e-16 / step.
                assert!(
                    (fd - jacobian.column(k)).norm() < 1e-5,
                    "column {k}: {fd} vs {}",
                    jacobian.column(k)
                );
            }
        }
    }

    #[test]
    fn fixed_normal_fit_recovers_the_truth_from_a_perturbed_start() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        for _ in 0..200 {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(4));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let current = image_plane(View::Current, &scene.current_normalized()).unwrap();
            let start = Rotation3::new(Vector3::new(0.03, -0.02, 0.05)) * scene.rotation;
            let fit = fit_fixed_normal(
                &desired,
                &current,
                &scene.normal,
                &start,
                &(scene.x_h() * 1.05),
                &Matrix2::identity(),
            );
            assert!(fit.converged);
            assert!(fit.cost <= fit.initial_cost);
            // Noise-free with the true normal: the truth to round-off.
            assert!(servo_geometry::rotation_angle_between(&fit.rotation, &scene.rotation) < 1e-10);
            assert!((fit.x_h - scene.x_h()).norm() < 1e-10);
        }
    }

    #[test]
    fn median_of_odd_and_even_lists() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn the_normal_is_unobservable_without_translation_and_sharpens_with_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(82);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(8));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let error = |x_h: Vector3<f64>| {
            normal_standard_error(&desired, &scene.normal, &scene.rotation, &x_h, &metric, 0.3)
        };
        assert!(error(Vector3::zeros()).is_infinite());
        let (smaller, small) = (error(scene.x_h() * 1e-4), error(scene.x_h() * 1e-3));
        assert!(small.is_finite() && small > 0.0 && error(scene.x_h()) < small);
        // The normal enters H only through x_h n*^T: near x_h = 0 the error scales like 1 / |x_h|.
        assert!(
            (smaller / small - 10.0).abs() < 0.01,
            "ratio {}",
            smaller / small
        );
    }
}

#[cfg(test)]
mod gate_tests {
    use super::*;
    use crate::synthetic::{add_noise, normalize, random_scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_gate_drops_one_gross_outlier_with_the_true_normal() {
        let mut rng = ChaCha8Rng::seed_from_u64(83);
        for _ in 0..50 {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(16));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let mut pixels = add_noise(&mut rng, &scene.current_px, 0.3);
            pixels[5] += Vector2::new(12.0, -9.0);
            let current =
                image_plane(View::Current, &normalize(&scene.intrinsics, &pixels)).unwrap();
            let settings = GateSettings {
                noise: 0.3,
                gate: 4.0,
                max_iterations: 50,
            };
            let (mut mask, mut work) = (Vec::new(), GateWork::default());
            gated_fit(
                &desired,
                &current,
                &scene.normal,
                (scene.rotation, scene.x_h()),
                &scene.intrinsics.pixel_metric(),
                &settings,
                &mut mask,
                &mut work,
            )
            .unwrap();
            let expected: Vec<bool> = (0..16).map(|k| k != 5).collect();
            assert_eq!(mask, expected, "distances {:?}", work.distances);
        }
    }
}

#[cfg(test)]
mod belief_tests {
    use super::*;
    use crate::synthetic::{add_noise, normalize, random_scene, Scene, SceneConfig};
    use crate::{image_plane, View};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use servo_geometry::{log_rotation, vector_angle};

    fn current_2d(scene: &Scene) -> Vec<Vector2<f64>> {
        image_plane(View::Current, &scene.current_normalized()).unwrap()
    }

    /// The scene's camera a fraction `s` of the way from the goal.
    fn towards_goal(scene: &Scene, s: f64) -> Scene {
        let rotation = Rotation3::new(log_rotation(&scene.rotation) * s);
        scene.moved_to(rotation, -(rotation * (scene.current_centre() * s)))
    }

    #[test]
    fn leave_one_out_distances_are_the_cost_reductions_of_refits_without_the_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(84);
        for points in [8usize, 16] {
            let scene = random_scene(&mut rng, &SceneConfig::with_points(points));
            let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
            let pixels = add_noise(&mut rng, &scene.current_px, 0.3);
            let current =
                image_plane(View::Current, &normalize(&scene.intrinsics, &pixels)).unwrap();
            let metric = scene.intrinsics.pixel_metric();
            let settings = GateSettings {
                noise: 0.3,
                gate: 100.0,
                max_iterations: 100,
            };
            let (mut mask, mut work) = (Vec::new(), GateWork::default());
            let fit = gated_fit(
                &desired,
                &current,
                &scene.normal,
                (scene.rotation, scene.x_h()),
                &metric,
                &settings,
                &mut mask,
                &mut work,
            )
            .unwrap();
            assert!(mask.iter().all(|&m| m));
            let full = fit_fixed_normal(
                &desired,
                &current,
                &scene.normal,
                &fit.rotation,
                &fit.x_h,
                &metric,
            );
            for k in 0..points {
                let others = |v: &[Vector2<f64>]| -> Vec<Vector2<f64>> {
                    (0..points).filter(|&j| j != k).map(|j| v[j]).collect()
                };
                let without = fit_fixed_normal(
                    &others(&desired),
                    &others(&current),
                    &scene.normal,
                    &full.rotation,
                    &full.x_h,
                    &metric,
                );
                let reduction = full.cost - without.cost;
                let d2 = work.distances[k].powi(2);
                // Exact for a linear model; the projection's curvature leaves
                // about 1% (a leverage error, as with I + H_kk in place of
                // I - H_kk, would be a factor (1 + h) / (1 - h), 2 or more at 8 points).
                assert!(
                    (reduction - d2).abs() <= 0.03 * reduction + 1e-6,
                    "{points} points, point {k}: refit lowers the cost by {reduction:.6}, d^2 = {d2:.6}"
                );
            }
        }
    }

    #[test]
    fn free_normal_jacobian_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(85);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(6));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let chart = NormalChart::at(&scene.normal);
        let (rotation, x_h, u) = (scene.rotation, scene.x_h(), Vector2::new(0.05, -0.08));
        let (n, tangents) = chart.normal_and_tangents(&u);
        let step = 1e-7;
        for m in &desired {
            let rows = free_normal_rows(
                &Projection::of(m, &n, &rotation, &x_h, &metric),
                &x_h,
                &tangents,
            );
            let predict = |d: &SVector<f64, 8>| {
                let w = Vector3::new(d[0], d[1], d[2]);
                let normal = chart.normal(&(u + Vector2::new(d[6], d[7])));
                Projection::of(
                    m,
                    &normal,
                    &(Rotation3::new(w) * rotation),
                    &(x_h + Vector3::new(d[3], d[4], d[5])),
                    &metric,
                )
                .predicted
            };
            for k in 0..8 {
                let mut delta = SVector::<f64, 8>::zeros();
                delta[k] = step;
                let fd = (predict(&delta) - predict(&-delta)) / (2.0 * step);
                let analytic = Vector2::new(rows[0][k], rows[1][k]);
                assert!(
                    (fd - analytic).norm() < 1e-5,
                    "column {k}: {fd} vs {analytic}"
                );
            }
        }
    }

    #[test]
    fn the_belief_averages_a_wrong_first_normal_away_like_an_information_filter() {
        let mut rng = ChaCha8Rng::seed_from_u64(86);
        let scene = random_scene(&mut rng, &SceneConfig::with_points(16));
        let desired = image_plane(View::Desired, &scene.desired_normalized()).unwrap();
        let metric = scene.intrinsics.pixel_metric();
        let mask = vec![true; desired.len()];
        // A first belief 3 deg off, with the information of the first frame.
        let axis = Unit::new_normalize(scene.normal.cross(&Vector3::x()));
        let wrong = Unit::new_normalize(
            Rotation3::from_axis_angle(&axis, 3f64.to_radians()) * scene.normal.into_inner(),
        );
        let mut belief =
            NormalBelief::from_frame(&desired, &wrong, &scene.rotation, &scene.x_h(), &metric);
        let mut state = (scene.rotation, scene.x_h());
        let initial_error = vector_angle(&belief.normal(), &scene.normal);
        let mut error = initial_error;
        let mut standard_error = belief.standard_error(0.3);
        for k in 1..=9 {
            // Noise-free frames close to the first: each carries about the first
            // frame's information, so the first frame's error is averaged down
            // to about 1 / (k + 1) of itself.
            let frame = towards_goal(&scene, 1.0 - 0.01 * k as f64);
            let stopping = GateSettings {
                noise: 0.3,
                gate: 4.0,
                max_iterations: 100,
            }
            .stopping();
            let ((rotation, x_h, normal), next, _) = belief
                .update(
                    &desired,
                    &current_2d(&frame),
                    &mask,
                    state,
                    &metric,
                    stopping,
                )
                .expect("converges");
            assert_eq!(normal, next.normal());
            assert!(next.standard_error(0.3) < standard_error);
            let next_error = vector_angle(&normal, &scene.normal);
            assert!(next_error < error, "frame {k}: {next_error} >= {error}");
            standard_error = next.standard_error(0.3);
            (belief, state, error) = (next, (rotation, x_h), next_error);
        }
        assert!(
            error < 0.15 * initial_error && error > 0.05 * initial_error,
            "after 10 frames: {:.4} deg of {:.4}",
            error.to_degrees(),
            initial_error.to_degrees()
        );
    }
}
