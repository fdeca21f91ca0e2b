//! Writes docs/vision-detection.md: the marker detector against the exact image
//! centroid of each disc, the perspective (and lens) bias of the centroid against
//! the projection of the disc's centre, and the time to render and detect a frame.
//!
//! `cargo run --release -p servo-vision --example detection_accuracy`

mod common;

use std::fmt::Write as _;
use std::time::Instant;

use common::{Blur, BlurredView, Outcome, Placement};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo_geometry::statistics::nearest_rank;
use servo_vision::detect::{Detector, DetectorConfig, ExpectedMarker, MarkerStatus};
use servo_vision::image::RgbImage;
use servo_vision::raster::Renderer;

const CASES: usize = 600;
const SEED: u64 = 2025;
/// Read noise levels of section (c), DN: none, a quiet sensor, ordinary and high gain.
const NOISE_DN: [f64; 4] = [0.0, 2.0, 5.0, 8.0];
/// Blurs of section (d): a lens out of focus (discs of 3 and 6 px), a camera
/// moving 4 and 8 px during the exposure.
const BLURS: [Blur; 4] = [
    Blur::Defocus { diameter_px: 3.0 },
    Blur::Defocus { diameter_px: 6.0 },
    Blur::Motion { length_px: 4.0 },
    Blur::Motion { length_px: 8.0 },
];

/// Percentiles of a list (sorted in place, nearest rank): median, 95th, max.
fn summary(values: &mut [f64]) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    let at = |q: f64| nearest_rank(values, q);
    (at(0.5), at(0.95), at(1.0))
}

/// One detected marker: its case's size and tilt, the camera, the errors.
struct Row {
    camera: usize,
    radius_px: f64,
    tilt_deg: f64,
    error_px: f64,
    bias_px: f64,
}

/// The table of median / max centroid bias (px) by image radius and tilt, over the rows `keep` accepts.
fn bias_table(doc: &mut String, rows: &[Row], keep: impl Fn(&Row) -> bool) {
    let sizes = [(5.0, 10.0), (10.0, 15.0), (15.0, 20.0)];
    let tilts = [(0.0, 20.0), (20.0, 40.0), (40.0, 60.0)];
    write!(doc, "| image radius \\ tilt |").unwrap();
    for (lo, hi) in tilts {
        write!(doc, " {lo:.0}-{hi:.0} deg |").unwrap();
    }
    writeln!(doc, "\n|---|---|---|---|").unwrap();
    for (s_lo, s_hi) in sizes {
        write!(doc, "| {s_lo:.0}-{s_hi:.0} px |").unwrap();
        for (t_lo, t_hi) in tilts {
            let mut b: Vec<f64> = rows
                .iter()
                .filter(|r| keep(r))
                .filter(|r| {
                    (s_lo..s_hi).contains(&r.radius_px) && (t_lo..t_hi).contains(&r.tilt_deg)
                })
                .map(|r| r.bias_px)
                .collect();
            if b.is_empty() {
                write!(doc, " - |").unwrap();
            } else {
                let (m, _, x) = summary(&mut b);
                write!(doc, " {m:.3} / {x:.3} |").unwrap();
            }
        }
        writeln!(doc).unwrap();
    }
}

fn main() {
    let renderers = common::renderers();
    let detector = Detector::new(DetectorConfig::default()).expect("defaults");
    let measured = measure(&renderers, &detector);
    let timing = time_a_frame(&renderers, &detector);
    let noise = measure_noise(&renderers, &detector);
    let blurred = measure_blur(&renderers, &detector);
    let mut doc = String::new();
    write_outcomes(&mut doc, &measured);
    let pass = write_accuracy(&mut doc, &measured.rows);
    write_bias(&mut doc, &measured.rows);
    // Reported, not asserted: its pass includes a time ratio, which a loaded
    // machine can move.
    write_noise(&mut doc, noise);
    write_blur(&mut doc, blurred);
    write_timing(&mut doc, timing);
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/vision-detection.md"
    );
    std::fs::write(path, &doc).expect("write docs/vision-detection.md");
    print!("{doc}");
    assert!(pass, "accuracy targets missed");
}

/// One read noise level of section (c): the markers wholly inside, those
/// detected and their centroid errors, and the detector's time on a noisy frame.
struct NoiseLevel {
    sigma: f64,
    inside: usize,
    errors: Vec<f64>,
    detect_ms: Vec<f64>,
}

/// The same [`CASES`] views at each of [`NOISE_DN`] (the noise from a stream
/// of its own), and the detector's time on one view with all 8 markers
/// inside at each level: 200 repetitions, the levels interleaved (A B C D A
/// B ...) so that the machine's load falls on all of them alike.
fn measure_noise(renderers: &[Renderer], detector: &Detector) -> Vec<NoiseLevel> {
    let mut full_view = None;
    let mut levels: Vec<NoiseLevel> = NOISE_DN
        .iter()
        .map(|&sigma| {
            let (mut views, mut noise) = (
                ChaCha8Rng::seed_from_u64(SEED),
                ChaCha8Rng::seed_from_u64(SEED + 1),
            );
            let (mut inside, mut errors) = (0, Vec::new());
            for k in 0..CASES {
                let case = common::random_case(&mut views, k % renderers.len());
                let Some(outcomes) =
                    common::run_noisy(&case, &renderers[case.camera], detector, sigma, &mut noise)
                else {
                    continue;
                };
                let all_inside = outcomes.iter().all(|o| o.placement == Placement::Inside);
                for o in outcomes.iter().filter(|o| o.placement == Placement::Inside) {
                    inside += 1;
                    if let MarkerStatus::Detected(found) = &o.status {
                        errors.push((found.centroid_px - o.truth.centroid_px).norm());
                    }
                }
                if all_inside && full_view.is_none() {
                    full_view = Some(case);
                }
            }
            NoiseLevel {
                sigma,
                inside,
                errors,
                detect_ms: Vec::new(),
            }
        })
        .collect();
    let case = full_view.expect("some view has every marker inside");
    let mut noise = ChaCha8Rng::seed_from_u64(SEED + 2);
    let images: Vec<RgbImage> = NOISE_DN
        .iter()
        .map(|&sigma| {
            let mut image = renderers[case.camera]
                .scene(&case.plate, &case.pose)
                .expect("valid")
                .render();
            common::add_read_noise(&mut image, sigma, &mut noise);
            image
        })
        .collect();
    let expected: Vec<ExpectedMarker> = (0..8)
        .map(|id| ExpectedMarker { id, area_px: 1.0 })
        .collect();
    for _ in 0..200 {
        for (level, image) in levels.iter_mut().zip(&images) {
            let start = Instant::now();
            std::hint::black_box(detector.detect(&image.view(), &expected).expect("valid"));
            level.detect_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    levels
}

/// (c): read noise, with whether every level detects every marker wholly
/// inside and the detector's time at the highest level is within 1.2x of the first.
fn write_noise(doc: &mut String, mut levels: Vec<NoiseLevel>) {
    writeln!(
        doc,
        "
## (c) Read noise
"
    )
    .unwrap();
    writeln!(
        doc,
        "The same {CASES} views with zero-mean Gaussian noise of sigma DN added to every 8-bit \
         channel (rounded, clamped; `common::add_read_noise`). The detector thresholds at 4 \
         standard deviations of the chroma noise it measures in each frame \
         (`detect::chroma_noise`), never at the noise it was given. Detection rate over the \
         markers wholly inside the image (2 px from every border); errors against the exact \
         image centroid; the detector's time on one noisy frame with all 8 markers inside, one \
         core, 200 repetitions interleaved across the levels (the render's own time does not \
         depend on the noise).\n"
    )
    .unwrap();
    writeln!(
        doc,
        "| read noise (DN) | detected / inside | median px | 95% px | max px | detect median ms | over 0 DN |
|---|---|---|---|---|---|---|"
    )
    .unwrap();
    let base = {
        let mut first = levels[0].detect_ms.clone();
        summary(&mut first).0
    };
    let mut pass = true;
    for level in &mut levels {
        let (m, p, x) = summary(&mut level.errors);
        let (t, _, _) = summary(&mut level.detect_ms);
        let detected = level.errors.len();
        pass &= detected == level.inside;
        writeln!(
            doc,
            "| {} | {detected} / {} | {m:.4} | {p:.4} | {x:.4} | {t:.3} | {:.2} |",
            level.sigma,
            level.inside,
            t / base
        )
        .unwrap();
    }
    let last = levels.last_mut().expect("levels");
    let (t, _, _) = summary(&mut last.detect_ms);
    pass &= t <= 1.2 * base;
    writeln!(
        doc,
        "
Pass/fail: every marker wholly inside detected at every level, and the detector's time \
         at {} DN within 1.2x of its time at 0 DN: **{}**.",
        last.sigma,
        if pass { "PASS" } else { "FAIL" }
    )
    .unwrap();
}

/// One blur at one read noise level of section (d): the markers wholly
/// inside (by the blur's reach too), those detected and their errors.
struct BlurLevel {
    blur: Blur,
    sigma: f64,
    inside: usize,
    errors: Vec<f64>,
    /// The markers inside not detected, by status.
    missed: std::collections::BTreeMap<&'static str, usize>,
}

/// The same [`CASES`] views under each of [`BLURS`] at each of
/// [`NOISE_DN`], each pair's noise from a stream of its own.
fn measure_blur(renderers: &[Renderer], detector: &Detector) -> Vec<BlurLevel> {
    let mut levels: Vec<BlurLevel> = BLURS
        .iter()
        .flat_map(|&blur| {
            NOISE_DN.iter().map(move |&sigma| BlurLevel {
                blur,
                sigma,
                inside: 0,
                errors: Vec::new(),
                missed: Default::default(),
            })
        })
        .collect();
    let mut streams: Vec<ChaCha8Rng> = (0..levels.len())
        .map(|k| ChaCha8Rng::seed_from_u64(SEED + 3 + k as u64))
        .collect();
    let mut views = ChaCha8Rng::seed_from_u64(SEED);
    for k in 0..CASES {
        let case = common::random_case(&mut views, k % renderers.len());
        for (b, &blur) in BLURS.iter().enumerate() {
            let Some(view) = BlurredView::new(&case, &renderers[case.camera], blur) else {
                continue;
            };
            for s in 0..NOISE_DN.len() {
                let at = b * NOISE_DN.len() + s;
                let level = &mut levels[at];
                let outcomes = view.detect(detector, level.sigma, &mut streams[at]);
                for o in outcomes.iter().filter(|o| o.placement == Placement::Inside) {
                    level.inside += 1;
                    let missed = match &o.status {
                        MarkerStatus::Detected(found) => {
                            level
                                .errors
                                .push((found.centroid_px - o.truth.centroid_px).norm());
                            continue;
                        }
                        MarkerStatus::Missing => "missing",
                        MarkerStatus::CutByBorder => "cut by border",
                        MarkerStatus::Merged { .. } => "merged",
                        MarkerStatus::PartlyHidden { .. } => "partly hidden",
                        MarkerStatus::Fragmented { .. } => "fragmented",
                    };
                    *level.missed.entry(missed).or_default() += 1;
                }
            }
        }
    }
    levels
}

/// (d): blur and read noise together.
fn write_blur(doc: &mut String, mut levels: Vec<BlurLevel>) {
    writeln!(
        doc,
        "
## (d) Blur with read noise

The same {CASES} views blurred, then noised as in (c). Defocus: every pixel the mean of a \
         uniform disc of the given diameter (`servo_vision::blur::blur_by_discs`, as the \
         simulator's thin lens draws it); its reference is the exact centroid (a symmetric blur \
         keeps it). Motion: the camera moving along its x axis during the exposure by about the \
         given length at the aim point, the mean of {} renders at the exposure's slice midpoints; \
         its reference is the exposure's mean image of the disc (the sub-frames' exact centroids \
         weighted by their areas). Markers wholly inside: 2 px from every border plus the blur's \
         reach (half the disc; the motion's both ends).
",
        common::MOTION_SUBFRAMES
    )
    .unwrap();
    writeln!(
        doc,
        "| blur | read noise (DN) | detected / inside | median px | 95% px | max px | not detected |
|---|---|---|---|---|---|---|"
    )
    .unwrap();
    for level in &mut levels {
        let blur = match level.blur {
            Blur::None => "none".to_owned(),
            Blur::Defocus { diameter_px } => format!("defocus, {diameter_px} px disc"),
            Blur::Motion { length_px } => format!("motion, {length_px} px"),
        };
        let detected = level.errors.len();
        let (m, p, x) = summary(&mut level.errors);
        let missed: Vec<String> = level
            .missed
            .iter()
            .map(|(why, n)| format!("{n} {why}"))
            .collect();
        writeln!(
            doc,
            "| {blur} | {} | {detected} / {} | {m:.4} | {p:.4} | {x:.4} | {} |",
            level.sigma,
            level.inside,
            if missed.is_empty() {
                "-".to_owned()
            } else {
                missed.join(", ")
            }
        )
        .unwrap();
    }
    writeln!(
        doc,
        "
A marker is judged against its exact area (5% either way), its measured area read against \
         its own light (the median coverage of the pixels deep inside it, `detect` module docs, \
         \"Illumination\"). A blur spreads a small disc's edge inwards: under an 8 px motion a \
         small disc keeps few wholly covered pixels, its light reads low and its area high \
         (\"merged\", the likely cause; not broken down by radius here); at 8 DN the noise puts faint blurred edges under the threshold \
         (\"partly hidden\")."
    )
    .unwrap();
}

/// The [`CASES`] random views: every detection's errors, the marker
/// outcomes by name, the views skipped.
struct Measured {
    rows: Vec<Row>,
    counts: std::collections::BTreeMap<&'static str, usize>,
    skipped: usize,
}

fn measure(renderers: &[Renderer], detector: &Detector) -> Measured {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut rows = Vec::new();
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    let mut skipped = 0;
    for k in 0..CASES {
        let case = common::random_case(&mut rng, k % renderers.len());
        let Some(outcomes) = common::run(&case, &renderers[case.camera], detector) else {
            skipped += 1;
            continue;
        };
        for Outcome {
            truth,
            placement,
            status,
            id,
        } in outcomes
        {
            let name = match (&status, placement) {
                (MarkerStatus::Detected(found), _) => {
                    rows.push(Row {
                        camera: case.camera,
                        radius_px: case.radius_px,
                        tilt_deg: case.tilt_deg,
                        error_px: (found.centroid_px - truth.centroid_px).norm(),
                        bias_px: (found.centroid_px - truth.centre_px).norm(),
                    });
                    "detected"
                }
                (MarkerStatus::Missing, Placement::Outside) => "missing (outside)",
                (MarkerStatus::CutByBorder, Placement::Border) => "cut by border",
                (MarkerStatus::Missing, Placement::Border) => "missing (at border)",
                _ => panic!(
                    "case {k}, marker {id}: unexpected {status:?} for a marker {placement:?}"
                ),
            };
            *counts.entry(name).or_default() += 1;
        }
    }
    Measured {
        rows,
        counts,
        skipped,
    }
}

/// Render and detect times of one frame (ms, 200 repetitions), and the
/// construction of one renderer (ms).
struct Timing {
    render_ms: Vec<f64>,
    detect_ms: Vec<f64>,
    build_ms: f64,
}

/// Timing: one full frame with all 8 markers in view, on one core.
fn time_a_frame(renderers: &[Renderer], detector: &Detector) -> Timing {
    let mut timing_rng = ChaCha8Rng::seed_from_u64(7);
    let timed = loop {
        let case = common::random_case(&mut timing_rng, 3);
        let outcomes = common::run(&case, &renderers[3], detector);
        if outcomes.is_some_and(|o| {
            o.iter()
                .all(|o| matches!(o.status, MarkerStatus::Detected(_)))
        }) {
            break case;
        }
    };
    let expected: Vec<ExpectedMarker> = (0..8)
        .map(|id| ExpectedMarker { id, area_px: 1.0 })
        .collect();
    let (mut render_ms, mut detect_ms) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let start = Instant::now();
        let image = renderers[3]
            .scene(&timed.plate, &timed.pose)
            .expect("valid")
            .render();
        let rendered = Instant::now();
        std::hint::black_box(detector.detect(&image.view(), &expected).expect("valid"));
        render_ms.push((rendered - start).as_secs_f64() * 1e3);
        detect_ms.push(rendered.elapsed().as_secs_f64() * 1e3);
    }
    let start = Instant::now();
    let _ = common::renderers();
    let build_ms = start.elapsed().as_secs_f64() * 1e3 / 4.0;
    Timing {
        render_ms,
        detect_ms,
        build_ms,
    }
}

/// The title, the setup and the marker outcomes.
fn write_outcomes(doc: &mut String, measured: &Measured) {
    let skipped = measured.skipped;
    writeln!(doc, "# Marker detection accuracy\n").unwrap();
    writeln!(
        doc,
        "Generated by `cargo run --release -p servo-vision --example detection_accuracy` \
         (seed {SEED}); do not edit by hand.\n"
    )
    .unwrap();
    writeln!(
        doc,
        "Setup: {CASES} random views ({skipped} skipped: a disc not wholly in front of the camera) \
         of the default scenario's 8-marker plate (layout spread 1.5x), 640 x 480 px, f = 800 px, \
         cycling through 4 lenses: none; barrel k1 = -0.3, k2 = 0.1; pincushion k1 = 0.3, \
         k2 = -0.1, k3 = 0.02; mixed k1 = -0.15, k2 = 0.05, p1 = 0.002, p2 = -0.002, k3 = -0.02. \
         Distance 0.3-0.8 m, tilt 0-60 deg, disc radius giving a nominal image radius of 5-20 px. \
         Noise-free 8-bit images from `raster` (8 x 8 supersampling of edge pixels). The \
         reference is `perspective::projected_disc`: the exact centroid of each disc's image \
         through the lens, by Gauss quadrature over the disc (no raster), which matches the \
         closed form (P2) to 1e-9 px for the pinhole.\n"
    )
    .unwrap();
    writeln!(doc, "Marker outcomes:\n").unwrap();
    writeln!(doc, "| status | markers |\n|---|---|").unwrap();
    for (name, count) in &measured.counts {
        writeln!(doc, "| {name} | {count} |").unwrap();
    }
}

/// (a): the centroid error by lens; whether it meets the targets.
fn write_accuracy(doc: &mut String, rows: &[Row]) -> bool {
    let mut errors: Vec<f64> = rows.iter().map(|r| r.error_px).collect();
    let (median, p95, max) = summary(&mut errors);
    let pass = median <= 0.05 && max <= 0.3;
    writeln!(doc, "\n## (a) Centroid against the exact image centroid\n").unwrap();
    writeln!(
        doc,
        "Pass/fail: median <= 0.05 px, max <= 0.3 px: **{}**.\n",
        if pass { "PASS" } else { "FAIL" }
    )
    .unwrap();
    writeln!(
        doc,
        "| lens | detections | median px | 95% px | max px |\n|---|---|---|---|---|"
    )
    .unwrap();
    let lenses = ["none", "barrel", "pincushion", "mixed"];
    for (c, lens) in lenses.iter().enumerate() {
        let mut e: Vec<f64> = rows
            .iter()
            .filter(|r| r.camera == c)
            .map(|r| r.error_px)
            .collect();
        let (m, p, x) = summary(&mut e);
        writeln!(doc, "| {lens} | {} | {m:.4} | {p:.4} | {x:.4} |", e.len()).unwrap();
    }
    writeln!(
        doc,
        "| all | {} | {median:.4} | {p95:.4} | {max:.4} |",
        rows.len()
    )
    .unwrap();
    pass
}

/// (b): the perspective (and lens) bias of the centroid.
fn write_bias(doc: &mut String, rows: &[Row]) {
    writeln!(
        doc,
        "\n## (b) Centroid against the projection of the disc's centre\n"
    )
    .unwrap();
    writeln!(
        doc,
        "The centroid of a disc's image is not the image of its centre. For the pinhole the \
         offset is (P3) in `perspective`: `rho^2 (n_z n_xy + sin^2(beta) c) / (1 - rho^2 sin^2(beta))`, \
         about `(rho_px^2 / f) sin(beta) (cos(beta) + |c| sin(beta))` px; a lens adds the curvature \
         of `D` over the disc. The detector does not correct it (it knows neither the normal nor \
         the depth); `perspective::centre_from_centroid` does, for a caller with a pose estimate. \
         Median / max of |centroid - projected centre|, px, all lenses:\n"
    )
    .unwrap();
    bias_table(doc, rows, |_| true);
    writeln!(doc, "\nPinhole only (perspective alone):\n").unwrap();
    bias_table(doc, rows, |r| r.camera == 0);
}

/// The time per frame.
fn write_timing(doc: &mut String, mut timing: Timing) {
    let (r_med, _, r_max) = summary(&mut timing.render_ms);
    let (d_med, _, d_max) = summary(&mut timing.detect_ms);
    let build_ms = timing.build_ms;
    writeln!(doc, "\n## Time per 640 x 480 frame, one core\n").unwrap();
    writeln!(
        doc,
        "One view with all 8 markers inside (mixed lens), 200 repetitions; target: render + detect <= 5 ms. \
         Also `cargo bench -p servo-vision --bench detect`.\n"
    )
    .unwrap();
    writeln!(doc, "| step | median ms | max ms |\n|---|---|---|").unwrap();
    writeln!(
        doc,
        "| render (`PlateScene::render`) | {r_med:.2} | {r_max:.2} |"
    )
    .unwrap();
    writeln!(
        doc,
        "| detect (`Detector::detect`) | {d_med:.2} | {d_max:.2} |"
    )
    .unwrap();
    writeln!(doc, "| total | {:.2} | |", r_med + d_med).unwrap();
    writeln!(
        doc,
        "\nOnce per camera, `Renderer::new` undistorts the 641 x 481 pixel-corner rays: {build_ms:.1} ms."
    )
    .unwrap();
}
