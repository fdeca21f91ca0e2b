//! The JSON interface of `servo homography`: estimate and decompose the
//! homography between a desired and a current image, with a stable schema.
//! Pure (no files, no terminal), so the CLI stays thin and the parser can be fuzzed.
//!
//! Input (JSON, unknown keys rejected; image points and intrinsics in pixels,
//! `(0, 0)` = centre of the top-left pixel; correspondence by index):
//! `{"intrinsics": {"fx", "fy", "cx", "cy", "skew" (optional, 0)},
//!   "desired": [[u, v], ...], "current": [[u, v], ...],
//!   "normal_prior": [x, y, z] (optional, the plane normal expected in F*),
//!   "prior_cone_deg": 30 (optional, needs normal_prior),
//!   "method": "exact4" | "dlt" | "refined" | "ransac" (optional; exact4 for 4
//!   points, refined for more), "ransac_threshold_px": 5 (optional, ransac only),
//!   "seed": 0 (optional, ransac only)}`.
//!
//! Output (schema `servo.homography/1`, matrices as arrays of rows):
//! `G` (p ~ G p*, scaled to g33 = 1 as in eq. 15), `H` (A^-1 G A, scaled by its
//! middle singular value, signed so (H m*)_3 > 0), `solutions` (every
//! `H = R + x_h n^T`: R maps F* to F, x_h = x_f / d*, n in F* or null for a pure
//! rotation, `valid` = all points in front of both cameras), `selected` (index,
//! or null), `ambiguous` (two valid solutions the input cannot tell apart),
//! `alpha` (z_i*/z_i per point), `theta_u_rad` (u theta of the selected R, or
//! null), `inliers`, `reprojection_rms_px` (over the inliers), `condition`
//! (reciprocal condition estimate of the linear solve, 1 = perfect).
//!
//! [`Verdict`] says whether a solution was selected, the result is ambiguous, or
//! no valid solution (within the cone) exists; bad input is an [`InputError`].

#![warn(missing_docs)]

use nalgebra::{Matrix3, Unit, Vector2, Vector3};
use serde::Deserialize;
use serde_json::{json, Value};
use servo_geometry::log_rotation;
use servo_vision::{
    decompose, estimate_homography, euclidean_homography, select_by_prior, Intrinsics, Method,
    RobustOptions, VisionError,
};

/// Default half-angle of the prior cone.
const DEFAULT_CONE_DEG: f64 = 30.0;
/// Default RANSAC threshold: 5 sigma of the transferred error for ~0.5 px point noise.
const DEFAULT_RANSAC_THRESHOLD_PX: f64 = 5.0;

/// Input that cannot be used; the message names the key and the fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// What the computation concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// One solution was selected (by the prior, or as the only valid one).
    Selected,
    /// Two valid solutions remain that the input cannot tell apart.
    Ambiguous,
    /// No valid solution (inside the prior's cone).
    NoSolution,
}

/// The result: the `servo.homography/1` JSON object, the verdict, and warnings
/// for a human reader.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// One JSON object, keys in schema order, one key per line.
    pub json: String,
    /// Selected, ambiguous or none.
    pub verdict: Verdict,
    /// Why nothing was selected, in words.
    pub warnings: Vec<String>,
}

/// Parses `text` (the input JSON), estimates, decomposes and renders.
///
/// ```
/// let input = r#"{"intrinsics": {"fx": 800, "fy": 800, "cx": 320, "cy": 240},
///   "desired": [[220, 140], [420, 140], [420, 340], [220, 340]],
///   "current": [[230, 150], [430, 150], [430, 350], [230, 350]],
///   "normal_prior": [0, 0, 1]}"#;
/// let report = servo_homography::run(input).unwrap();
/// assert_eq!(report.verdict, servo_homography::Verdict::Selected);
/// assert!(report.json.contains("\"schema\": \"servo.homography/1\""));
/// assert!(servo_homography::run("{}").is_err());
/// ```
pub fn run(text: &str) -> Result<Report, InputError> {
    let input: Input =
        serde_json::from_str(text).map_err(|e| InputError(format!("invalid input: {e}")))?;
    let (fields, verdict, warnings) = compute(&input)?;
    Ok(Report {
        json: render(&fields),
        verdict,
        warnings,
    })
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    intrinsics: IntrinsicsInput,
    // Shapes are checked after parsing: serde's fixed-size arrays report a
    // wrong length as "trailing characters", which names nothing.
    desired: Vec<Vec<f64>>,
    current: Vec<Vec<f64>>,
    normal_prior: Option<Vec<f64>>,
    prior_cone_deg: Option<f64>,
    method: Option<MethodName>,
    ransac_threshold_px: Option<f64>,
    seed: Option<u64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct IntrinsicsInput {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    skew: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum MethodName {
    Exact4,
    Dlt,
    Refined,
    Ransac,
}

fn bad(error: VisionError) -> InputError {
    InputError(error.to_string())
}

type Fields = Vec<(&'static str, Value)>;

fn compute(input: &Input) -> Result<(Fields, Verdict, Vec<String>), InputError> {
    let i = &input.intrinsics;
    let intrinsics = Intrinsics::new(i.fx, i.fy, i.cx, i.cy, i.skew).map_err(bad)?;
    let desired = points("desired", &input.desired)?;
    let current = points("current", &input.current)?;
    let method = input.method.unwrap_or(if desired.len() == 4 {
        MethodName::Exact4
    } else {
        MethodName::Refined
    });
    if !matches!(method, MethodName::Ransac)
        && (input.ransac_threshold_px.is_some() || input.seed.is_some())
    {
        return Err(InputError(
            "ransac_threshold_px and seed apply only to \"method\": \"ransac\"; remove them or choose ransac"
                .to_owned(),
        ));
    }
    let method = match method {
        MethodName::Exact4 => Method::Exact4,
        MethodName::Dlt => Method::Dlt,
        MethodName::Refined => Method::Refined,
        MethodName::Ransac => Method::Robust(RobustOptions::new(
            input
                .ransac_threshold_px
                .unwrap_or(DEFAULT_RANSAC_THRESHOLD_PX),
            input.seed.unwrap_or(0),
        )),
    };
    let prior = match (&input.normal_prior, input.prior_cone_deg) {
        (None, Some(_)) => {
            return Err(InputError(
                "prior_cone_deg needs normal_prior; give both or neither".to_owned(),
            ))
        }
        (None, None) => None,
        (Some(n), cone) => {
            let [x, y, z] = n.as_slice() else {
                return Err(InputError(format!(
                    "normal_prior: a normal is [x, y, z], got {} numbers",
                    n.len()
                )));
            };
            let n = Vector3::new(*x, *y, *z);
            let norm = n.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(InputError(format!(
                    "normal_prior must be a non-zero finite vector, got {n:?}"
                )));
            }
            let cone = cone.unwrap_or(DEFAULT_CONE_DEG);
            if !(cone > 0.0 && cone < 180.0) {
                return Err(InputError(format!(
                    "prior_cone_deg = {cone}: must lie in (0, 180)"
                )));
            }
            Some((Unit::new_normalize(n), cone.to_radians()))
        }
    };

    let estimate = estimate_homography(&desired, &current, method).map_err(bad)?;
    let h = euclidean_homography(&estimate.matrix, &intrinsics);
    let desired_m: Vec<Vector3<f64>> = desired
        .iter()
        .map(|p| intrinsics.pixel_to_normalized(p))
        .collect();
    let current_m: Vec<Vector3<f64>> = current
        .iter()
        .map(|p| intrinsics.pixel_to_normalized(p))
        .collect();
    // Validity is judged on the inliers only: an outlier says nothing about the plane.
    let inlier = |points: &[Vector3<f64>]| -> Vec<Vector3<f64>> {
        points
            .iter()
            .zip(&estimate.inliers)
            .filter(|(_, &m)| m)
            .map(|(p, _)| *p)
            .collect()
    };
    let decomposition = decompose(&h, &inlier(&desired_m), &inlier(&current_m)).map_err(bad)?;
    let valid = decomposition.valid();
    let mut warnings = Vec::new();
    let (selected, verdict) = match &prior {
        Some((normal, cone)) => match select_by_prior(&decomposition, normal, *cone) {
            Ok(selection) => (Some(selection.index), Verdict::Selected),
            Err(VisionError::Ambiguous { .. }) => (None, Verdict::Ambiguous),
            Err(error) => {
                warnings.push(error.to_string());
                (None, Verdict::NoSolution)
            }
        },
        None => match valid.as_slice() {
            [index] => (Some(*index), Verdict::Selected),
            [] => {
                warnings.push(
                    VisionError::NoValidSolution {
                        candidates: decomposition.candidates.len(),
                    }
                    .to_string(),
                );
                (None, Verdict::NoSolution)
            }
            _ => (None, Verdict::Ambiguous),
        },
    };
    let ambiguous = verdict == Verdict::Ambiguous;
    if ambiguous {
        warnings.push(
            "two valid solutions remain; give a normal_prior (and prior_cone_deg) to choose".into(),
        );
    }
    let g = estimate.matrix;
    let g = if g[(2, 2)].abs() > 1e-12 * g.norm() {
        g / g[(2, 2)]
    } else {
        g
    };
    let solutions: Vec<Value> = decomposition
        .candidates
        .iter()
        .map(|c| {
            json!({
                "R": rows(c.rotation.matrix()),
                "x_h": c.x_h.as_slice(),
                "n": c.normal.map(|n| n.as_slice().to_vec()),
                "valid": c.valid,
            })
        })
        .collect();
    let output = vec![
        ("schema", json!("servo.homography/1")),
        ("G", json!(rows(&g))),
        ("H", json!(rows(&decomposition.homography))),
        ("solutions", Value::Array(solutions)),
        ("selected", json!(selected)),
        ("ambiguous", json!(ambiguous)),
        ("alpha", json!(decomposition.alpha(&desired_m))),
        (
            "theta_u_rad",
            json!(
                selected.map(|k| log_rotation(&decomposition.candidates[k].rotation)
                    .as_slice()
                    .to_vec())
            ),
        ),
        ("inliers", json!(estimate.inliers)),
        ("reprojection_rms_px", json!(estimate.rms)),
        ("condition", json!(estimate.rcond)),
    ];
    Ok((output, verdict, warnings))
}

/// One JSON object, keys in schema order, one key per line (matrices and
/// vectors compact on their line, one solution per line): valid JSON that reads
/// like a table.
fn render(fields: &[(&str, Value)]) -> String {
    let mut out = String::from("{\n");
    for (k, (key, value)) in fields.iter().enumerate() {
        let separator = if k + 1 < fields.len() { "," } else { "" };
        match value {
            Value::Array(items) if items.iter().all(Value::is_object) && !items.is_empty() => {
                out += &format!("  \"{key}\": [\n");
                for (j, item) in items.iter().enumerate() {
                    let comma = if j + 1 < items.len() { "," } else { "" };
                    out += &format!("    {item}{comma}\n");
                }
                out += &format!("  ]{separator}\n");
            }
            _ => out += &format!("  \"{key}\": {value}{separator}\n"),
        }
    }
    out + "}"
}

/// `[[u, v], ...]` as pixels, each point checked for its two coordinates.
fn points(key: &str, values: &[Vec<f64>]) -> Result<Vec<Vector2<f64>>, InputError> {
    values
        .iter()
        .enumerate()
        .map(|(index, p)| match p.as_slice() {
            [u, v] => Ok(Vector2::new(*u, *v)),
            _ => Err(InputError(format!(
                "{key}[{index}]: a point is [u, v] in pixels, got {} numbers",
                p.len()
            ))),
        })
        .collect()
}

fn rows(m: &Matrix3<f64>) -> Vec<[f64; 3]> {
    (0..3).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]).collect()
}
