//! Typed errors of the vision crate. Every degenerate-geometry error carries a
//! dimensionless conditioning figure ([`VisionError::condition`]) so a caller can
//! see how far the input was from being usable.

use std::fmt;

/// Which image a point belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// The desired (reference) image, points `p_i*` / `m_i*`.
    Desired,
    /// The current image, points `p_i` / `m_i`.
    Current,
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            View::Desired => "desired",
            View::Current => "current",
        })
    }
}

/// Everything that can go wrong in the vision layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    /// An intrinsic parameter is out of its domain.
    #[error("intrinsics: {field} = {value}: {requirement}")]
    InvalidIntrinsics {
        /// The parameter: `"fx"`, `"fy"`, `"cx"`, `"cy"` or `"skew"`.
        field: &'static str,
        /// The rejected value, in pixels.
        value: f64,
        /// What the parameter must satisfy.
        requirement: &'static str,
    },
    /// A point with depth `z <= 0` (or not finite) cannot be projected.
    #[error("point behind the camera (depth z = {depth}); only points with finite z > 0 project")]
    BehindCamera {
        /// The point's `z` in the camera frame (the input's length unit).
        depth: f64,
    },
    /// The two point lists do not pair up.
    #[error("{desired} desired points but {current} current points; correspondences pair up by index, give the same number of each")]
    CountMismatch {
        /// Number of desired-image points (the estimators' `src`).
        desired: usize,
        /// Number of current-image points (the estimators' `dst`).
        current: usize,
    },
    /// Not enough correspondences.
    #[error("{given} correspondences given; a homography needs at least {required}")]
    TooFewPoints {
        /// Correspondences supplied.
        given: usize,
        /// The minimum the estimator needs (4).
        required: usize,
    },
    /// A coordinate is NaN or infinite (or a normalized point has a third component that is not positive).
    #[error("{view} point {index} is not a finite image point")]
    NonFinite {
        /// The image of the offending point.
        view: View,
        /// Its index in that image's point list.
        index: usize,
    },
    /// Two points of one image coincide.
    #[error("{view} points {first} and {second} coincide (separation {separation:.3e} of the point spread); every correspondence needs its own point")]
    DuplicatePoints {
        /// The image in which the points coincide.
        view: View,
        /// Index of the first of the two points.
        first: usize,
        /// Index of the second point (`> first`).
        second: usize,
        /// Distance between the two points divided by the RMS distance of all points to their centroid.
        separation: f64,
    },
    /// Three of four points lie on a line: the 4-point system (16) is singular.
    #[error("{view} points {indices:?} are collinear (triangle area {area:.3e} of the spread squared); no three of four points may lie on a line")]
    Collinear {
        /// The image in which the points are collinear.
        view: View,
        /// Indices of the three collinear points (the smallest triangle).
        indices: [usize; 3],
        /// Triangle area in Hartley-normalized coordinates (centroid 0, mean distance sqrt 2),
        /// where a well-spread quadrilateral has areas of order 1.
        area: f64,
    },
    /// The linear homography system is numerically singular.
    #[error("the homography system is near-singular (reciprocal condition {rcond:.3e}, below {threshold:.1e}): the points are close to a degenerate layout (e.g. most of them on one line)")]
    IllConditioned {
        /// Reciprocal condition estimate of the system (pivot ratio; 1 is perfect,
        /// 0 when the solve broke down).
        rcond: f64,
        /// The smallest accepted `rcond` ([`MIN_RCOND`](crate::homography::MIN_RCOND)
        /// for the homography solve; 0 when [`decompose`](crate::decompose) finds
        /// a rank-deficient `H`).
        threshold: f64,
    },
    /// A parameter of an estimator or tracker is out of its domain.
    #[error("{name} = {value}: {requirement}")]
    InvalidParameter {
        /// The parameter, as the caller knows it (e.g. `"ransac threshold"`).
        name: &'static str,
        /// The rejected value (NaN when the parameter is not a single number).
        value: f64,
        /// What the parameter must satisfy.
        requirement: &'static str,
    },
    /// The robust estimator could not find a consensus set.
    #[error("robust estimation found at most {best} inliers; at least {required} are needed (raise the threshold or check the correspondences)")]
    TooFewInliers {
        /// Inliers left: those of the best RANSAC consensus set, or those the
        /// outlier gate of the fixed-normal fit kept.
        best: usize,
        /// The minimum number of inliers the fit needs (4).
        required: usize,
    },
    /// No decomposition candidate has all points in front of both cameras.
    #[error("no decomposition of the homography puts all points in front of both cameras ({candidates} candidates checked)")]
    NoValidSolution {
        /// Number of decomposition candidates examined (4, or 1 for a pure rotation).
        candidates: usize,
    },
    /// Both physically valid candidates lie within the prior cone.
    #[error("ambiguous: both valid solutions have normals within the {cone_deg:.1} deg prior cone (at {angles_deg:.1?} deg from the prior); narrow the cone or improve the prior")]
    Ambiguous {
        /// Angles (deg) between the prior and the normals of the first two valid
        /// candidates inside the cone.
        angles_deg: [f64; 2],
        /// Half-angle of the prior cone (deg).
        cone_deg: f64,
    },
    /// No physically valid candidate lies within the prior cone.
    #[error("no valid solution within the {cone_deg:.1} deg prior cone (closest valid normal at {closest_deg:.1} deg); check the normal prior")]
    NoSolutionInCone {
        /// Angle (deg) between the prior and the closest valid candidate's normal.
        closest_deg: f64,
        /// Half-angle of the prior cone (deg).
        cone_deg: f64,
    },
    /// An iterative fit hit its iteration cap before its stopping rule held, or
    /// reached a non-finite cost; its result is not used.
    #[error("the fit did not converge ({iterations} iterations, cost {cost:.3e}); the last good estimate is kept")]
    FitDidNotConverge {
        /// Linearizations spent.
        iterations: usize,
        /// The cost reached (sum of squared residuals, units of the fit's metric).
        cost: f64,
    },
    /// The estimated motion puts a point on or behind the current camera.
    #[error("the estimated motion puts desired point {index} behind the current camera ((H m*)_3 = {value:.3e})")]
    PointBehindCurrent {
        /// Index of the desired point `m_i*`.
        index: usize,
        /// `(H m_i*)_3 = 1 / alpha_i` (eqs. 10-11), which must be `> 0`.
        value: f64,
    },
}

impl VisionError {
    /// The conditioning figure of a degenerate-geometry error (`separation`, `area` or
    /// `rcond`; small means degenerate), `None` for the other errors.
    pub fn condition(&self) -> Option<f64> {
        match self {
            VisionError::DuplicatePoints { separation, .. } => Some(*separation),
            VisionError::Collinear { area, .. } => Some(*area),
            VisionError::IllConditioned { rcond, .. } => Some(*rcond),
            _ => None,
        }
    }
}
