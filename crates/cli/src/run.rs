//! `servo run [SCENARIO] [--set key.path=value ...] [--json] [--out DIR]`.

use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use servo_sim::observe::{CsvTrajectory, Observer, ObserverError, Snapshot};
use servo_sim::scenario::Mode;
use servo_sim::{RunSummary, Simulation, StopReason};

use crate::output::print_line;
use crate::recording::{Destination, RecordOptions, Recorder};
use crate::{BadInput, Outcome};

/// Run a scenario headless and print its summary.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A shipped scenario name (see `servo scenario list`) or a path to a TOML file.
    #[arg(default_value = "default")]
    pub scenario: String,
    /// Override a key: a dotted TOML path and a TOML value, e.g. `--set camera.noise_px=0.0`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Print the summary as one JSON object (`servo.run/8`) on stdout, and nothing else.
    #[arg(long)]
    pub json: bool,
    /// Write `summary.json` and `trajectory.csv` into this directory (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Save a Rerun recording of the run to FILE (open it with `rerun FILE`; see docs/recording.md).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["spawn", "connect"])]
    pub rrd: Option<PathBuf>,
    /// Start a Rerun viewer (the `rerun` binary on PATH) and stream the run to it.
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// Stream the run to a running Rerun viewer: `host:port` or `rerun+http://host:port/proxy`.
    #[arg(long, value_name = "ADDR")]
    pub connect: Option<String>,
    /// Re-run episode ID of the sweep in DIR (its scenario and overrides; SCENARIO and --set are not taken).
    #[arg(long, value_name = "DIR:ID", conflicts_with = "overrides")]
    pub episode: Option<String>,
}

impl RunArgs {
    /// Where `--rrd`, `--spawn` or `--connect` send the recording; `None` records nothing.
    fn recording(&self) -> Option<Destination> {
        match (&self.rrd, self.spawn, &self.connect) {
            (Some(file), _, _) => Some(Destination::File(file.clone())),
            (None, true, _) => Some(Destination::Spawn),
            (None, false, Some(addr)) => Some(Destination::Connect(addr.clone())),
            (None, false, None) => None,
        }
    }
}

/// Shows simulated time against the duration on a terminal.
struct Progress {
    bar: indicatif::ProgressBar,
    duration_s: f64,
    started: std::time::Instant,
    shown: bool,
}

impl Observer for Progress {
    fn name(&self) -> &str {
        "progress"
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        // Only runs longer than a couple of seconds show anything.
        if !self.shown && self.started.elapsed().as_secs_f64() > 2.0 {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr_with_hz(4));
            self.shown = true;
        }
        if self.shown && snapshot.tick.is_multiple_of(15) {
            self.bar
                .set_position((snapshot.time_s / self.duration_s * 1000.0) as u64);
            self.bar.set_message(format!(
                "t = {:5.1} s   error {:8.3} mm {:7.3} deg",
                snapshot.time_s,
                snapshot.true_error.translation_m * 1e3,
                snapshot.true_error.rotation_deg
            ));
        }
        Ok(())
    }
}

/// Remembers the true error of the first tick (after one camera period), so the
/// summary can say roughly where the run started.
#[derive(Default)]
struct StartError(Option<servo_sim::summary::PoseError>);

impl Observer for StartError {
    fn name(&self) -> &str {
        "start error"
    }
    fn on_tick(&mut self, snapshot: &Snapshot) -> Result<(), ObserverError> {
        if snapshot.tick == 0 {
            self.0 = Some(snapshot.true_error);
        }
        Ok(())
    }
}

pub fn run(args: RunArgs) -> anyhow::Result<Outcome> {
    let result = run_inner(&args);
    if args.json {
        if let Err(error) = &result {
            if crate::exit::is_bad_input(error) {
                let object = serde_json::json!({
                    "schema": "servo.error/1",
                    "error": crate::exit::one_line(error),
                });
                // The error itself is the result; a failure to print it changes nothing.
                let _ = print_line(object.to_string());
            }
        }
    }
    result
}

fn run_inner(args: &RunArgs) -> anyhow::Result<Outcome> {
    let (scenario, overrides) = match &args.episode {
        Some(spec) => episode_input(spec)?,
        None => (args.scenario.clone(), args.overrides.clone()),
    };
    let simulation = Simulation::load(&scenario, &overrides).map_err(BadInput::new)?;
    let stop = crate::interrupt::flag();

    let mut csv = match &args.out {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("--out {}: cannot create the directory", dir.display()))?;
            let path = dir.join("trajectory.csv");
            let file = std::fs::File::create(&path)
                .with_context(|| format!("cannot write {}", path.display()))?;
            Some(CsvTrajectory::new(std::io::BufWriter::new(file)))
        }
        None => None,
    };
    let show_progress = !args.json && std::io::stderr().is_terminal();
    let mut progress = show_progress.then(|| {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} [{bar:30}] {msg}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        Progress {
            bar,
            duration_s: simulation.config().duration_s,
            started: std::time::Instant::now(),
            shown: false,
        }
    });

    let mut start = StartError::default();
    // Opened before the run so that a bad destination fails fast.
    let destination = args.recording();
    let mut recorder = match &destination {
        Some(destination) => Some(
            Recorder::new(
                destination,
                &simulation.config().name,
                RecordOptions::default(),
            )
            .map_err(BadInput::new)?,
        ),
        None => None,
    };

    let mut observers: Vec<&mut dyn Observer> = vec![&mut start];
    if let Some(recorder) = recorder.as_mut() {
        observers.push(recorder);
    }
    if let Some(csv) = csv.as_mut() {
        observers.push(csv);
    }
    if let Some(progress) = progress.as_mut() {
        observers.push(progress);
    }
    let mut summary = simulation
        .run_default(&mut observers, &stop)
        .map_err(BadInput::new)?;
    drop(observers);
    if let Some(recorder) = recorder {
        recorder.finish().context("the Rerun recording")?;
        summary.recording = destination.as_ref().map(Destination::describe);
    }
    if let Some(progress) = progress {
        progress.bar.finish_and_clear();
    }
    if let (Some(dir), Some(csv)) = (&args.out, csv) {
        csv.finish()
            .with_context(|| format!("cannot write {}", dir.join("trajectory.csv").display()))?;
        let path = dir.join("summary.json");
        std::fs::write(&path, summary.to_json() + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print_line(if args.json {
        summary.to_json()
    } else {
        human_summary(
            &summary,
            simulation.config().mode,
            start.0,
            certified_gains(simulation.config()),
            args.out.as_deref(),
            destination.as_ref(),
        )
    })?;
    Ok(match summary.stop_reason {
        StopReason::Converged => Outcome::Success,
        StopReason::Interrupted => Outcome::Interrupted,
        StopReason::Timeout | StopReason::Fault => Outcome::Failed,
    })
}

/// `--episode DIR:ID`: the scenario and the overrides of that episode.
fn episode_input(spec: &str) -> anyhow::Result<(String, Vec<String>)> {
    let (dir, id) = spec
        .rsplit_once(':')
        .and_then(|(dir, id)| Some((dir, id.parse::<u64>().ok()?)))
        .ok_or_else(|| {
            BadInput::new(anyhow::anyhow!(
                "--episode {spec}: expected DIR:ID, a sweep directory and an episode id"
            ))
        })?;
    let (manifest, episode) =
        servo_batch::episode_of(std::path::Path::new(dir), id).map_err(BadInput::new)?;
    Ok((manifest.scenario, episode.overrides))
}

/// The summary for a reader: the verdict first, then what it rests on.
fn human_summary(
    s: &RunSummary,
    mode: Mode,
    start: Option<servo_sim::summary::PoseError>,
    certified: Option<String>,
    out: Option<&std::path::Path>,
    recording: Option<&Destination>,
) -> String {
    let mut lines = Vec::new();
    let verdict = match s.stop_reason {
        StopReason::Converged => format!(
            "converged in {:.2} s",
            s.time_to_converge_s.unwrap_or(s.sim_time_s)
        ),
        StopReason::Timeout => format!("did not converge within {:.1} s (timeout)", s.sim_time_s),
        StopReason::Fault => {
            let fault = s.fault.as_ref().expect("a fault stop has a fault");
            format!(
                "stopped by a fault at t = {:.2} s: {} ({})",
                fault.time_s,
                fault.kind.as_str(),
                fault.detail
            )
        }
        StopReason::Interrupted => format!("interrupted at t = {:.2} s", s.sim_time_s),
    };
    lines.push(format!(
        "scenario `{}`, controller {}, seed {}: {verdict}",
        s.scenario, s.controller, s.seed
    ));
    if let Some(e) = start {
        lines.push(format!(
            "  the camera started about {:.1} mm and {:.2} deg away from the pose where its target image was taught",
            e.translation_m * 1e3,
            e.rotation_deg
        ));
    }
    lines.push(format!(
        "  final camera pose error vs the taught pose: {:.4} mm, {:.4} deg (mean over the last {:.0} s: {:.4} mm, {:.4} deg)",
        s.final_error.translation_m * 1e3,
        s.final_error.rotation_deg,
        s.final_error_window.window_s,
        s.final_error_window.translation_m * 1e3,
        s.final_error_window.rotation_deg
    ));
    let t = &s.true_check;
    lines.push(format!(
        "  truth's verdict (evaluation only): {} the [evaluation] tolerance of {} mm and {} deg{}{}",
        if t.converged { "within" } else { "not within" },
        t.translation_m * 1e3,
        t.rotation_deg,
        t.within_since_s
            .map_or(String::new(), |since| format!(" since {since:.2} s")),
        if t.declared_but_wrong {
            "; the measured verdict `converged` is wrong"
        } else {
            ""
        }
    ));
    let r = &s.convergence_rule;
    lines.push(format!(
        "  measured rule: asked to resolve {} deg and {} of d* at {:.0}% confidence; resolved {}",
        r.true_rotation_deg,
        r.true_translation,
        100.0 * r.confidence,
        match (r.resolved_rotation_deg, r.resolved_translation) {
            (Some(rotation), Some(translation)) =>
                format!("{rotation:.4} deg and {translation:.2e} at best"),
            _ => "nothing (no full window)".to_owned(),
        }
    ));
    lines.push(format!(
        "  simulated {:.2} s in {:.2} s of wall time ({:.0}x real time), after {:.2} s of teaching",
        s.sim_time_s, s.wall_time_s, s.real_time_factor, s.teach_wall_time_s
    ));
    lines.push(match (mode, s.max_joint_speed_ratio, s.min_limit_margin_rad) {
        (Mode::Dynamic | Mode::Torque, Some(speed), Some(margin)) => format!(
            "  joints: peak speed {:.0}% of the limit commanded, {:.0}% measured; closest approach to a position limit {:.3} rad{}",
            speed.commanded * 100.0,
            speed.measured * 100.0,
            margin,
            s.max_torque_ratio.map_or(String::new(), |r| format!(
                "; peak torque {:.0}% of the effort asked",
                r * 100.0
            ))
        ),
        _ => "  joints: not simulated (kinematic mode: the flange moves exactly as commanded)"
            .to_owned(),
    });
    if let Some(stop) = &s.safe_stop {
        lines.push(format!(
            "  safe stop: {} after the fault; the flange moved {:.3} mm and turned {:.4} deg, peak joint speed {:.4} rad/s",
            match stop.time_to_rest_s {
                Some(t) => format!("at rest {t:.3} s"),
                None => format!(
                    "NOT at rest {:.0} s",
                    servo_sim::simulation::SAFE_STOP_MAX_S
                ),
            },
            stop.flange_travel_m * 1e3,
            stop.flange_rotation_deg,
            stop.peak_joint_speed_rad_s
        ));
    }
    let v = &s.vision;
    if v.rejected_points + v.rejected_frames > 0 {
        lines.push(format!(
            "  vision: {} points rejected by the residual gate, {} frames rejected (twist held)",
            v.rejected_points, v.rejected_frames
        ));
    }
    lines.extend(certified);
    lines.push(match &s.robust_law {
        Some(checks) => {
            let a = &checks.assumptions;
            let mut line = format!(
                "  robust-law assumptions (ground truth): mount angle within bound {}, z_max bounds depth {}, t_off within t_max {}",
                yes(a.theta_0_within_bound),
                yes(a.z_max_bounds_depth),
                yes(a.t_off_within_t_max)
            );
            match (&checks.envelope, &checks.envelope_absent) {
                (Some(e), _) => line.push_str(&format!(
                    "; V(t) at most {:.3}x its envelope",
                    e.worst_ratio
                )),
                (None, Some(why)) => line.push_str(&format!("; no envelope: {why}")),
                (None, None) => {}
            }
            line.push_str(&format!(
                "\n  gain check: continuous time {}; sampled loop {}; dropped frames {}; servos {}; not modelled, so not certified: {}",
                checks.certificate.continuous_time,
                checks.certificate.sampled_loop,
                checks.certificate.drops,
                checks.certificate.servos,
                checks.certificate.not_modelled.join(", ")
            ));
            line
        }
        None => format!(
            "  law checks: none (`{}` is not the scenario's robust law: no envelope, no assumption checks)",
            s.controller
        ),
    });
    for warning in &s.warnings {
        lines.push(format!("  warning: {warning}"));
    }
    if !s.overrides.is_empty() {
        lines.push(format!(
            "  overrides: {}",
            serde_json::Value::Object(s.overrides.clone())
        ));
    }
    if let Some(dir) = out {
        lines.push(format!(
            "  wrote {0}/summary.json and {0}/trajectory.csv",
            dir.display()
        ));
    }
    match recording {
        Some(Destination::File(file)) => {
            let file = file.display();
            lines.push(format!(
                "  recorded to {file} (open it with `rerun {file}`)"
            ))
        }
        Some(viewer) => lines.push(format!("  streamed to {}", viewer.describe())),
        None => {}
    }
    lines.push("  (--json prints this summary as JSON)".to_owned());
    lines.join("\n")
}

/// The line naming the gains `controller.gains = "certified"` chose.
fn certified_gains(config: &servo_sim::scenario::Config) -> Option<String> {
    let servo_sim::scenario::Law::Robust(law) = &config.controller.law else {
        return None;
    };
    let gains = law.config().gains;
    config.controller.certified_gains.then(|| format!(
        "  gains: certified (the fastest certified decay for this bound, camera and, at the velocity interface, servos): k_v = {:.6}, k_w = {:.6}, k_n1 = {:.6}",
        gains.k_v, gains.k_w, gains.k_n1
    ))
}

fn yes(held: bool) -> &'static str {
    if held {
        "yes"
    } else {
        "NO"
    }
}
