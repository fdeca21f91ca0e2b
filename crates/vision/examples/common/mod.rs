//! Random views of the marker plate with exact references, shared by the
//! detection-accuracy example, its test and the detection bench.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::Rng;
use servo_vision::detect::{Detector, ExpectedMarker, MarkerStatus, PALETTE};
use servo_vision::image::RgbImage;
use servo_vision::perspective::{projected_disc, DiscInCamera, ProjectedDisc};
use servo_vision::raster::{Disc, Plate, RenderOptions, Renderer};
use servo_vision::{CameraModel, Distortion, Intrinsics};

/// Image size.
pub const WIDTH: usize = 640;
pub const HEIGHT: usize = 480;
/// The default scenario's 8 features (assets/scenarios/default.toml), m, spread by
/// [`SPREAD`] so that discs of 20 px at 0.8 m keep a gap.
pub const SPREAD: f64 = 1.5;
pub const LAYOUT: [[f64; 2]; 8] = [
    [-0.080, -0.070],
    [0.070, -0.080],
    [0.085, 0.060],
    [-0.060, 0.080],
    [0.000, -0.030],
    [0.030, 0.025],
    [-0.035, 0.010],
    [0.050, -0.045],
];

/// The cameras the cases cycle through: a pinhole and three lenses spanning the
/// realistic range (strong barrel, strong pincushion, mixed with tangential terms).
pub fn cameras() -> Vec<CameraModel> {
    let a = Intrinsics::new(800.0, 800.0, 319.5, 239.5, 0.0).expect("valid");
    [
        Distortion::none(),
        Distortion::new(-0.3, 0.1, 0.0, 0.0, 0.0).expect("finite"),
        Distortion::new(0.3, -0.1, 0.0, 0.0, 0.02).expect("finite"),
        Distortion::new(-0.15, 0.05, 0.002, -0.002, -0.02).expect("finite"),
    ]
    .map(|lens| CameraModel::new(a, lens))
    .to_vec()
}

/// A renderer per camera, 8 x 8 supersampling.
pub fn renderers() -> Vec<Renderer> {
    cameras()
        .into_iter()
        .map(|camera| {
            Renderer::new(camera, WIDTH, HEIGHT, RenderOptions::default()).expect("valid")
        })
        .collect()
}

/// One random view.
#[derive(Debug, Clone)]
pub struct Case {
    /// Index into [`cameras`].
    pub camera: usize,
    /// Camera pose in the plate frame.
    pub pose: Isometry3<f64>,
    pub plate: Plate,
    /// The discs' nominal image radius `f r / d`, px (d: distance to the aim point).
    pub radius_px: f64,
    /// Angle between the optical axis and the plate normal, degrees.
    pub tilt_deg: f64,
}

/// A view of the 8-marker plate: distance 0.3-0.8 m to an aim point within 3 cm of
/// the plate centre, tilt 0-60 degrees about a random axis, random roll, disc
/// radius such that the nominal image radius is 5-20 px.
pub fn random_case(rng: &mut impl Rng, camera: usize) -> Case {
    let f = 800.0;
    let distance = rng.random_range(0.3..0.8);
    let radius_px = rng.random_range(5.0..20.0);
    let tilt = rng.random_range(0.0f64..60.0).to_radians();
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    let aim = Vector3::new(
        rng.random_range(-0.03..0.03),
        rng.random_range(-0.03..0.03),
        0.0,
    );
    // Camera x from a random direction in the plate plane.
    let roll = rng.random_range(0.0..std::f64::consts::TAU);
    let pose = look_at(&aim, distance, tilt, azimuth, roll);
    let radius = radius_px * distance / f;
    let plate = Plate {
        size: Vector2::new(0.36, 0.36),
        colour: [230, 230, 230],
        discs: LAYOUT
            .iter()
            .zip(PALETTE)
            .map(|(&[x, y], colour)| Disc {
                centre: Vector2::new(x, y) * SPREAD,
                radius,
                colour,
            })
            .collect(),
        tags: Vec::new(),
    };
    Case {
        camera,
        pose,
        plate,
        radius_px,
        tilt_deg: tilt.to_degrees(),
    }
}

/// A camera looking at `aim` (plate frame) from `distance`, its axis `tilt`
/// (rad) off the plate's normal towards `azimuth`, its x axis along the plate
/// direction `roll` (projected off the axis).
pub fn look_at(
    aim: &Vector3<f64>,
    distance: f64,
    tilt: f64,
    azimuth: f64,
    roll: f64,
) -> Isometry3<f64> {
    let axis = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
    let position = aim + Rotation3::from_scaled_axis(axis * tilt) * Vector3::z() * distance;
    let z = (aim - position).normalize();
    let hint = Vector3::new(roll.cos(), roll.sin(), 0.0);
    let x = (hint - z * z.dot(&hint)).normalize();
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, z.cross(&x), z]));
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Where a marker's exact image lies relative to the image frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placement {
    /// Wholly inside, 2 px from every border.
    Inside,
    /// Wholly outside by 2 px.
    Outside,
    /// Near or across a border: either status is legitimate.
    Border,
}

/// One marker of one case: truth and what the detector said.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub id: u32,
    pub truth: ProjectedDisc,
    pub placement: Placement,
    pub status: MarkerStatus,
}

/// The exact image of every marker, where it lies, and the detector's report.
/// Returns `None` for a case where some disc is not wholly in front of the camera.
pub fn run(case: &Case, renderer: &Renderer, detector: &Detector) -> Option<Vec<Outcome>> {
    // Noiseless: the generator is never drawn from.
    let mut unused = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    run_noisy(case, renderer, detector, 0.0, &mut unused)
}

/// Zero-mean Gaussian noise of `sigma` (8-bit units) on every channel, rounded
/// and clamped: a sensor's read noise (a reference independent of the
/// simulator's table-driven one).
pub fn add_read_noise(image: &mut RgbImage, sigma: f64, rng: &mut impl Rng) {
    if sigma == 0.0 {
        return;
    }
    let normal = rand_distr::Normal::new(0.0, sigma).expect("a finite sigma");
    for c in &mut image.data {
        *c = (f64::from(*c) + rng.sample(normal))
            .round()
            .clamp(0.0, 255.0) as u8;
    }
}

/// [`run`] with read noise of `sigma` added to the rendered image.
pub fn run_noisy(
    case: &Case,
    renderer: &Renderer,
    detector: &Detector,
    sigma: f64,
    rng: &mut impl Rng,
) -> Option<Vec<Outcome>> {
    let view = BlurredView::new(case, renderer, Blur::None)?;
    Some(view.detect(detector, sigma, rng))
}

/// Blur of a view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Blur {
    None,
    /// A thin lens's defocus: a uniform disc of this diameter everywhere
    /// (`servo_vision::blur`).
    Defocus {
        diameter_px: f64,
    },
    /// The camera moving along its x axis during the exposure, by about this
    /// many pixels at the aim point: the mean of [`MOTION_SUBFRAMES`] renders
    /// at the exposure's slice midpoints.
    Motion {
        length_px: f64,
    },
}

/// Sub-frames a motion blur integrates (1/32 of an 8 px motion apart, finer
/// than the simulator's 0.5 px).
pub const MOTION_SUBFRAMES: usize = 16;

/// A case's image under a blur, before noise, with each marker's exact
/// reference: for a motion, the exposure's mean image of the marker (its
/// centroid the area-weighted mean of the sub-frames' centroids, its area
/// their mean; the rest of the reference from the middle pose).
pub struct BlurredView {
    image: RgbImage,
    truths: Vec<ProjectedDisc>,
    placements: Vec<Placement>,
}

impl BlurredView {
    /// `None` for a case where some disc is not wholly in front of the camera.
    pub fn new(case: &Case, renderer: &Renderer, blur: Blur) -> Option<Self> {
        let camera = renderer.camera();
        let exact = |pose: &Isometry3<f64>| -> Option<Vec<ProjectedDisc>> {
            case.plate
                .discs
                .iter()
                .map(|d| {
                    projected_disc(camera, &DiscInCamera::seen_from(pose, &d.centre, d.radius))
                })
                .collect()
        };
        let render =
            |pose: &Isometry3<f64>| renderer.scene(&case.plate, pose).expect("valid").render();
        let inside_by = |margin: f64, poses: &[Isometry3<f64>]| -> Vec<Placement> {
            case.plate
                .discs
                .iter()
                .map(|disc| {
                    let each: Vec<Placement> = poses
                        .iter()
                        .map(|p| placement(p, camera, disc, margin))
                        .collect();
                    if each.iter().all(|p| *p == Placement::Inside) {
                        Placement::Inside
                    } else if each.iter().all(|p| *p == Placement::Outside) {
                        Placement::Outside
                    } else {
                        Placement::Border
                    }
                })
                .collect()
        };
        Some(match blur {
            Blur::None => Self {
                image: render(&case.pose),
                truths: exact(&case.pose)?,
                placements: inside_by(2.0, &[case.pose]),
            },
            Blur::Defocus { diameter_px } => {
                let image = render(&case.pose);
                let diameters = vec![diameter_px as f32; image.width * image.height];
                Self {
                    image: servo_vision::blur::blur_by_discs(&image, &diameters),
                    truths: exact(&case.pose)?,
                    placements: inside_by(2.0 + diameter_px / 2.0, &[case.pose]),
                }
            }
            Blur::Motion { length_px } => {
                // Metres a pixel at the aim point: r / radius_px.
                let travel = length_px * case.plate.discs[0].radius / case.radius_px;
                let poses: Vec<Isometry3<f64>> = (0..MOTION_SUBFRAMES)
                    .map(|k| {
                        let s = (k as f64 + 0.5) / MOTION_SUBFRAMES as f64 - 0.5;
                        case.pose * Translation3::new(s * travel, 0.0, 0.0)
                    })
                    .collect();
                let mut sum = vec![0u16; 3 * WIDTH * HEIGHT];
                for pose in &poses {
                    for (total, c) in sum.iter_mut().zip(render(pose).data) {
                        *total += u16::from(c);
                    }
                }
                let n = MOTION_SUBFRAMES as u16;
                let image = RgbImage {
                    width: WIDTH,
                    height: HEIGHT,
                    data: sum.iter().map(|&s| ((s + n / 2) / n) as u8).collect(),
                };
                let slices: Vec<Vec<ProjectedDisc>> =
                    poses.iter().map(exact).collect::<Option<_>>()?;
                let middle = exact(&case.pose)?;
                let truths = middle
                    .iter()
                    .enumerate()
                    .map(|(id, mid)| {
                        let area: f64 = slices.iter().map(|s| s[id].area_px).sum();
                        let weighted = slices.iter().fold(Vector2::zeros(), |acc, s| {
                            acc + s[id].centroid_px * s[id].area_px
                        });
                        ProjectedDisc {
                            area_px: area / MOTION_SUBFRAMES as f64,
                            centroid_px: weighted / area,
                            ..*mid
                        }
                    })
                    .collect();
                Self {
                    image,
                    truths,
                    placements: inside_by(2.0, &[poses[0], poses[MOTION_SUBFRAMES - 1]]),
                }
            }
        })
    }

    /// The detector's report on the view with read noise of `sigma`.
    pub fn detect(&self, detector: &Detector, sigma: f64, rng: &mut impl Rng) -> Vec<Outcome> {
        let mut image = self.image.clone();
        add_read_noise(&mut image, sigma, rng);
        let expected: Vec<ExpectedMarker> = self
            .truths
            .iter()
            .enumerate()
            .map(|(id, t)| ExpectedMarker {
                id: id as u32,
                area_px: t.area_px,
            })
            .collect();
        let reports = detector.detect(&image.view(), &expected).expect("valid");
        reports
            .into_iter()
            .zip(&self.truths)
            .zip(&self.placements)
            .map(|((report, truth), placement)| Outcome {
                id: report.id,
                truth: *truth,
                placement: *placement,
                status: report.status,
            })
            .collect()
    }
}

/// Inside / outside / border, `margin` px from the frame, from 256 boundary
/// points of the exact image seen from `pose`.
fn placement(pose: &Isometry3<f64>, camera: &CameraModel, disc: &Disc, margin: f64) -> Placement {
    let (mut inside, mut outside) = (true, true);
    for k in 0..256 {
        let t = std::f64::consts::TAU * k as f64 / 256.0;
        let p = disc.centre + disc.radius * Vector2::new(t.cos(), t.sin());
        let local = pose.inverse_transform_point(&p.push(0.0).into()).coords;
        let pixel = camera.project(&local).expect("in front");
        let (lo, hi) = (
            Vector2::repeat(-0.5 + margin),
            Vector2::new(WIDTH as f64, HEIGHT as f64) - Vector2::repeat(0.5 + margin),
        );
        inside &= pixel.x > lo.x && pixel.y > lo.y && pixel.x < hi.x && pixel.y < hi.y;
        let (lo, hi) = (
            Vector2::repeat(-0.5 - margin),
            Vector2::new(WIDTH as f64, HEIGHT as f64) + Vector2::repeat(margin - 0.5),
        );
        outside &= pixel.x < lo.x || pixel.y < lo.y || pixel.x > hi.x || pixel.y > hi.y;
    }
    if inside {
        Placement::Inside
    } else if outside {
        Placement::Outside
    } else {
        Placement::Border
    }
}
