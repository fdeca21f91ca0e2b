//! `servo render [SCENARIO] [--set key=value ...] [--at desired|initial|SECONDS] [--ideal] --png FILE`:
//! a snapshot of the camera's view, rendered from the true camera pose through
//! the true camera model (plate, marker discs, the arm's links, the
//! lighting), then formed as the scenario's camera reads it out: defocus,
//! vignetting, shot and read noise (the run's first noise draws). A still
//! view has no motion blur; a run's recording shows it. `--ideal` writes the
//! renderer's image alone. `--markers-json FILE` writes each marker's colour
//! and exact image centroid (the truth), which `tools/opencv-check.py`
//! compares with OpenCV's moments of the PNG.
//!
//! `desired` and `initial` place the arm kinematically at those configurations
//! (at rest, no gravity sag); `SECONDS` runs the scenario's own controller up to
//! that servo time and renders the true poses of the tick that reaches it.

use std::path::PathBuf;

use anyhow::{anyhow, Context};
use clap::Args as ClapArgs;
use servo_sim::observe::{Observer, ObserverError, Snapshot};
use servo_sim::{Simulation, StopFlag};

use crate::output::print_line;
use crate::{BadInput, Outcome};

/// Arguments of `servo render`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// A shipped scenario name or a path to a TOML file.
    #[arg(default_value = "default")]
    pub scenario: String,
    /// Override a key: a dotted TOML path and a TOML value.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Where the camera is: `desired`, `initial`, or a servo time in seconds.
    #[arg(
        long,
        default_value = "desired",
        value_name = "desired|initial|SECONDS"
    )]
    pub at: String,
    /// The PNG file to write.
    #[arg(long, value_name = "FILE")]
    pub png: PathBuf,
    /// The renderer's image alone: no defocus, vignetting or sensor noise.
    #[arg(long)]
    pub ideal: bool,
    /// Also write, as JSON, each marker's colour, exact image centroid and
    /// area through the true lens, or each tag's exact corners (the truth,
    /// unoccluded), for checking a detector.
    #[arg(long, value_name = "FILE")]
    pub markers_json: Option<PathBuf>,
}

/// When to take the view.
enum At {
    Desired,
    Initial,
    Seconds(f64),
}

fn parse_at(at: &str) -> anyhow::Result<At> {
    match at {
        "desired" => Ok(At::Desired),
        "initial" => Ok(At::Initial),
        other => match other.parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(At::Seconds(t)),
            _ => Err(BadInput::new(anyhow!(
                "--at {other}: allowed: `desired`, `initial`, or a servo time in seconds >= 0"
            ))),
        },
    }
}

/// Keeps the first snapshot at or after a servo time, then asks the run to stop.
struct StopAt {
    time_s: f64,
    stop: StopFlag,
    snapshot: Option<Snapshot>,
}

impl Observer for StopAt {
    fn name(&self) -> &str {
        "render --at"
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        if self.snapshot.is_none() && snapshot.time_s >= self.time_s {
            let mut kept = snapshot.clone();
            kept.image = None;
            self.snapshot = Some(kept);
            self.stop.request();
        }
        Ok(())
    }
}

/// Renders and writes the snapshot.
pub fn run(args: Args) -> anyhow::Result<Outcome> {
    let at = parse_at(&args.at)?;
    let simulation = Simulation::load(&args.scenario, &args.overrides).map_err(BadInput::new)?;
    let view = simulation.camera_view().map_err(BadInput::new)?;
    let (desired, initial) = simulation.configurations();
    let (camera, links, when) = match at {
        At::Desired => {
            let (c, l) = simulation.poses_at(desired);
            (c, l, "at the desired configuration".to_owned())
        }
        At::Initial => {
            let (c, l) = simulation.poses_at(initial);
            (c, l, "at the initial configuration".to_owned())
        }
        At::Seconds(time_s) => {
            let stop = StopFlag::new();
            let mut observer = StopAt {
                time_s,
                stop: stop.clone(),
                snapshot: None,
            };
            simulation
                .run_default(&mut [&mut observer], &stop)
                .map_err(BadInput::new)?;
            let snapshot = observer.snapshot.ok_or_else(|| {
                BadInput::new(anyhow!(
                    "--at {time_s}: the run stopped before t = {time_s} s; allowed: a time within the run"
                ))
            })?;
            (
                snapshot.camera_pose,
                snapshot.link_poses,
                format!("at t = {:.3} s of the run", snapshot.time_s),
            )
        }
    };
    let image = if args.ideal {
        view.render(&camera, &links)
    } else {
        view.sensor_image(&camera, &links)
    };
    let buffer = image::RgbImage::from_raw(image.width as u32, image.height as u32, image.data)
        .context("the rendered image has the size it says")?;
    buffer
        .save_with_format(&args.png, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write the PNG", args.png.display()))?;
    if let Some(path) = &args.markers_json {
        let renderer = view.renderer();
        let in_plate = renderer.plate_pose().inverse() * camera;
        let markers: Vec<serde_json::Value> = renderer
            .plate()
            .discs
            .iter()
            .zip(renderer.true_centroids_px(&in_plate))
            .zip(renderer.true_areas_px(&in_plate))
            .enumerate()
            .map(|(id, ((disc, centroid), area))| {
                serde_json::json!({
                    "id": id,
                    "colour": disc.colour,
                    "centroid_px": centroid.map(|c| [c.x, c.y]),
                    "area_px": area,
                })
            })
            .collect();
        // A tag target's features are its tags' corners, four a tag.
        let target = &simulation.config().target;
        let tags: Vec<serde_json::Value> = target
            .tags
            .iter()
            .flat_map(|layout| layout.tags.iter().map(|(id, _)| *id))
            .zip(target.features.chunks_exact(4))
            .map(|(id, corners)| {
                let corners: Vec<Option<[f64; 2]>> = corners
                    .iter()
                    .map(|c| renderer.true_pixel(&in_plate, c).map(|p| [p.x, p.y]))
                    .collect();
                serde_json::json!({ "id": id, "corners_px": corners })
            })
            .collect();
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "scenario": simulation.config().name,
            "png": args.png,
            "ideal": args.ideal,
            "markers": markers,
            "tags": tags,
        }))?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("{}: cannot write the markers' JSON", path.display()))?;
    }
    print_line(format!(
        "wrote {} ({} x {}): the camera of `{}` {when}",
        args.png.display(),
        buffer.width(),
        buffer.height(),
        simulation.config().name
    ))?;
    Ok(Outcome::Success)
}
