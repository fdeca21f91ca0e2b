//! A small dense Levenberg-Marquardt driver shared by the 8-parameter homography
//! refinement and the 6-parameter fixed-normal fit, plus a full-pivot linear solve.

use nalgebra::{SMatrix, SVector};

/// A nonlinear least-squares problem `min sum_i |r_i(x)|^2` on a manifold of
/// dimension `P` (the update is a retraction, e.g. `R <- exp(w) R`).
pub(crate) trait LeastSquares<const P: usize> {
    type State: Clone;
    /// `sum |r|^2` at `state`.
    fn cost(&self, state: &Self::State) -> f64;
    /// The normal equations at `state`: `(cost, J^T J, J^T r)`.
    fn linearize(&self, state: &Self::State) -> (f64, SMatrix<f64, P, P>, SVector<f64, P>);
    /// The state moved by the tangent step `delta`.
    fn retract(&self, state: &Self::State, delta: &SVector<f64, P>) -> Self::State;
}

/// What the driver returns.
#[derive(Debug, Clone)]
pub(crate) struct Minimized<S> {
    pub state: S,
    pub initial_cost: f64,
    pub cost: f64,
    pub iterations: usize,
}

/// Relative stationarity at which the driver stops: `|J^T r| <= GRADIENT_TOL |J|_F |r|`.
/// Three orders tighter than the accuracy tests ask (1e-9), so the tests check
/// convergence rather than this constant.
const GRADIENT_TOL: f64 = 1e-12;

/// Levenberg-Marquardt with multiplicative damping on the diagonal of `J^T J`.
///
/// Only steps that lower the cost are accepted, so the final cost never exceeds
/// the initial one. Stops when the relative gradient is below [`GRADIENT_TOL`],
/// when no damped step lowers the cost (the round-off floor), or after
/// `max_iterations` linearizations.
pub(crate) fn levenberg_marquardt<const P: usize, L: LeastSquares<P>>(
    problem: &L,
    initial: L::State,
    max_iterations: usize,
) -> Minimized<L::State> {
    let mut state = initial;
    let mut lambda = 0.0; // start as Gauss-Newton: the seeds are close to the optimum
    let mut iterations = 0;
    let (mut cost, mut jtj, mut jtr) = problem.linearize(&state);
    let initial_cost = cost;
    while iterations < max_iterations {
        iterations += 1;
        let jacobian_norm = jtj.trace().sqrt();
        if jtr.norm() <= GRADIENT_TOL * jacobian_norm * cost.sqrt() || cost == 0.0 {
            break;
        }
        let mut accepted = false;
        while lambda <= 1e12 {
            let mut damped = jtj;
            for k in 0..P {
                damped[(k, k)] *= 1.0 + lambda;
            }
            let Some(cholesky) = damped.cholesky() else {
                lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
                continue;
            };
            let delta = -cholesky.solve(&jtr);
            let candidate = problem.retract(&state, &delta);
            let candidate_cost = problem.cost(&candidate);
            if candidate_cost < cost {
                state = candidate;
                accepted = true;
                lambda = if lambda < 1e-9 { 0.0 } else { lambda * 0.1 };
                break;
            }
            lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
        }
        if !accepted {
            break; // no direction lowers the cost: at the round-off floor
        }
        (cost, jtj, jtr) = problem.linearize(&state);
    }
    Minimized {
        state,
        initial_cost,
        cost,
        iterations,
    }
}

/// Solves `a x = b` by Gaussian elimination with complete pivoting.
///
/// Returns the solution and the pivot ratio `min |pivot| / max |pivot|`, a cheap
/// estimate of the reciprocal condition number (complete pivoting reveals rank),
/// or `None` when a pivot is exactly zero.
pub(crate) fn solve_full_pivot<const N: usize>(
    mut a: SMatrix<f64, N, N>,
    mut b: SVector<f64, N>,
) -> Option<(SVector<f64, N>, f64)> {
    let mut column_of = [0usize; N];
    for (k, c) in column_of.iter_mut().enumerate() {
        *c = k;
    }
    let (mut largest, mut smallest) = (0.0f64, f64::INFINITY);
    for k in 0..N {
        let (mut pr, mut pc, mut best) = (k, k, -1.0);
        for r in k..N {
            for c in k..N {
                let v = a[(r, c)].abs();
                if v > best {
                    (pr, pc, best) = (r, c, v);
                }
            }
        }
        if best == 0.0 || !best.is_finite() {
            return None;
        }
        largest = largest.max(best);
        smallest = smallest.min(best);
        a.swap_rows(k, pr);
        b.swap_rows(k, pr);
        a.swap_columns(k, pc);
        column_of.swap(k, pc);
        let pivot = a[(k, k)];
        for r in k + 1..N {
            let factor = a[(r, k)] / pivot;
            if factor != 0.0 {
                for c in k..N {
                    a[(r, c)] -= factor * a[(k, c)];
                }
                b[r] -= factor * b[k];
            }
        }
    }
    let mut y = SVector::<f64, N>::zeros();
    for k in (0..N).rev() {
        let mut s = b[k];
        for c in k + 1..N {
            s -= a[(k, c)] * y[c];
        }
        y[k] = s / a[(k, k)];
    }
    let mut x = SVector::<f64, N>::zeros();
    for k in 0..N {
        x[column_of[k]] = y[k];
    }
    Some((x, smallest / largest))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn full_pivot_solve_matches_and_reports_singularity() {
        let a = Matrix3::new(2.0, 1.0, 0.5, -1.0, 3.0, 0.25, 0.3, -0.2, 4.0);
        let x = Vector3::new(0.7, -1.1, 2.3);
        let (solved, rcond) = solve_full_pivot(a, a * x).unwrap();
        assert!((solved - x).norm() < 1e-14);
        assert!(rcond > 0.1 && rcond <= 1.0);
        let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0);
        assert!(solve_full_pivot(singular, Vector3::new(1.0, 2.0, 3.0))
            .map_or(true, |(_, r)| r < 1e-15));
    }
}
