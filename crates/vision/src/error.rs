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
        field: &'static str,
        value: f64,
        requirement: &'static str,
    },
    /// A point with depth `z <= 0` (or not finite) cannot be projected.
    #[error("point behind the camera (depth z = {depth}); only points with finite z > 0 project")]
    BehindCamera { depth: f64 },
    /// The two point lists do not pair up.
    #[error("{desired} desired points but {current} current points; correspondences pair up by index, give the same number of each")]
    CountMismatch { desired: usize, current: usize },
    /// Not enough correspondences.
    #[error("{given} correspondences given; a homography needs at least {required}")]
    TooFewPoints { given: usize, required: usize },
    /// A coordinate is NaN or infinite (or a normalized point has a third component that is not positive).
    #[error("{view} point {index} is not a finite image point")]
    NonFinite { view: View, index: usize },
    /// Two points of one image coincide.
    #[error("{view} points {first} and {second} coincide (separation {separation:.3e} of the point spread); every correspondence needs its own point")]
    DuplicatePoints {
        view: View,
        first: usize,
        second: usize,
        /// Distance between the two points divided by the RMS distance of all points to their centroid.
        separation: f64,
    },
    /// Three of four points lie on a line: the 4-point system (16) is singular.
    #[error("{view} points {indices:?} are collinear (triangle area {area:.3e} of the spread squared); no three of four points may lie on a line")]
    Collinear {
        view: View,
        indices: [usize; 3],
        /// Triangle area in Hartley-normalized coordinates (centroid 0, mean distance sqrt 2),
        /// where a well-spread quadrilateral has areas of order 1.
        area: f64,
    },
    /// The linear homography system is numerically singular.
    #[error("the homography system is near-singular (reciprocal condition {rcond:.3e}, below {threshold:.1e}): the points are close to a degenerate layout (e.g. most of them on one line)")]
    IllConditioned { rcond: f64, threshold: f64 },
    /// A parameter of an estimator or tracker is out of its domain.
    #[error("{name} = {value}: {requirement}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
    /// The robust estimator could not find a consensus set.
    #[error("robust estimation found at most {best} inliers; at least {required} are needed (raise the threshold or check the correspondences)")]
    TooFewInliers { best: usize, required: usize },
    /// No decomposition candidate has all points in front of both cameras.
    #[error("no decomposition of the homography puts all points in front of both cameras ({candidates} candidates checked)")]
    NoValidSolution { candidates: usize },
    /// Both physically valid candidates lie within the prior cone.
    #[error("ambiguous: both valid solutions have normals within the {cone_deg:.1} deg prior cone (at {angles_deg:.1?} deg from the prior); narrow the cone or improve the prior")]
    Ambiguous { angles_deg: [f64; 2], cone_deg: f64 },
    /// No physically valid candidate lies within the prior cone.
    #[error("no valid solution within the {cone_deg:.1} deg prior cone (closest valid normal at {closest_deg:.1} deg); check the normal prior")]
    NoSolutionInCone { closest_deg: f64, cone_deg: f64 },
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
    PointBehindCurrent { index: usize, value: f64 },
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
