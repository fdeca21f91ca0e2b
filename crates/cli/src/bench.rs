//! `servo bench [--json] [--quick]`: the speed figures of `servo_sim::bench`
//! for the `default` and `rendered` scenarios, measured on one pinned thread,
//! and the throughput of a sweep on one core and on all cores, printed beside
//! the machine they were measured on.

use std::time::Instant;

use anyhow::Context;
use clap::Args as ClapArgs;
use rayon::prelude::*;
use serde::Serialize;
use servo_batch::{plan_of, run_episode};
use servo_sim::bench::{self, BenchOptions, BenchReport, Cores, Figure};
use servo_sim::{SharedTeach, Simulation, StopFlag};
use servo_sweep::store::{Manifest, MANIFEST_SCHEMA};
use servo_sweep::Episode;

use crate::output::print_line;
use crate::{BadInput, Outcome};

/// Measure the simulator's speed and a sweep's throughput: medians over
/// repeats, with their spread.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Print the report as one JSON object (`servo.bench/1`) on stdout, and nothing else.
    #[arg(long)]
    pub json: bool,
    /// A smoke measurement in seconds (3 short repeats, one run of each
    /// scenario, one round of 4 sweep episodes), for CI.
    #[arg(long)]
    pub quick: bool,
}

/// `servo.bench/1`: the simulator's figures and the sweep's throughput.
#[derive(Debug, Serialize)]
struct Report {
    #[serde(flatten)]
    simulator: BenchReport,
    sweep: SweepThroughput,
}

/// A sweep's episodes per second on one core and on every core, measured in
/// interleaved rounds (one core, all cores, one core, ...) on the same episodes.
#[derive(Debug, Serialize)]
struct SweepThroughput {
    /// The sweep, as `servo sweep` arguments.
    sweep: String,
    /// Episodes per round.
    episodes: usize,
    /// Cores of the all-cores rounds (one worker thread pinned to each).
    cores: usize,
    /// Episodes per second on one core, per round.
    one_core_episodes_per_s: Figure,
    /// Episodes per second on all cores, per round.
    all_cores_episodes_per_s: Figure,
    /// Per round: the all-cores rate over the one-core rate of the round before.
    speedup: Figure,
    /// CPU time per episode on one core, per round, s (where the platform says).
    one_core_cpu_s_per_episode: Option<Figure>,
    /// CPU time per episode on all cores, per round, s: above the one-core
    /// figure, the cores slow each other down (shared caches, clocks, the host).
    all_cores_cpu_s_per_episode: Option<Figure>,
}

/// One round's episodes per second and CPU seconds per episode.
struct Round {
    episodes_per_s: f64,
    cpu_s_per_episode: Option<f64>,
}

/// The throughput sweep: `default` with its mount and start turned about random
/// axes, so that episodes differ in length as a sweep's do.
const THROUGHPUT_VARY: [&str; 2] = ["mount=rotation(0,40)", "initial.camera=rotation(0,10)"];

/// Runs `episodes` once on a pool of one worker pinned to each of `workers`
/// (indices into `cores`).
fn round(
    scenario: &str,
    episodes: &[Episode],
    cores: &Cores,
    workers: &[usize],
) -> anyhow::Result<Round> {
    let (cores, workers) = (cores.clone(), workers.to_vec());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers.len())
        .start_handler(move |i| {
            cores.pin(workers[i]);
        })
        .build()
        .context("the sweep's thread pool")?;
    let stop = StopFlag::new();
    let (start, cpu_start) = (Instant::now(), bench::process_cpu_seconds());
    pool.install(|| {
        episodes.par_iter().try_for_each(|episode| {
            run_episode(
                scenario,
                episode,
                None,
                None,
                &stop,
                &mut SharedTeach::new(),
            )
            .map(drop)
        })
    })?;
    let n = episodes.len() as f64;
    Ok(Round {
        episodes_per_s: n / start.elapsed().as_secs_f64(),
        cpu_s_per_episode: cpu_start
            .zip(bench::process_cpu_seconds())
            .map(|(a, b)| (b - a) / n),
    })
}

/// Measures [`SweepThroughput`]: `cases` episodes, `rounds` rounds of each.
fn sweep_throughput(cores: &Cores, cases: u64, rounds: usize) -> anyhow::Result<SweepThroughput> {
    let manifest = Manifest {
        schema: MANIFEST_SCHEMA.to_owned(),
        servo_version: env!("CARGO_PKG_VERSION").to_owned(),
        scenario: "default".to_owned(),
        runs: cases,
        seed: 1,
        set: Vec::new(),
        vary: THROUGHPUT_VARY.iter().map(|v| v.to_string()).collect(),
        controllers: Vec::new(),
        shard: None,
    };
    let plan = plan_of(&manifest).map_err(BadInput::new)?;
    let episodes: Vec<Episode> = (0..plan.episodes())
        .map(|id| plan.episode(id))
        .collect::<Result<_, _>>()?;
    let all: Vec<usize> = (0..cores.len().max(1)).collect();
    let last = [all.len() - 1];
    let (mut one, mut every) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        one.push(round(&manifest.scenario, &episodes, cores, &last)?);
        every.push(round(&manifest.scenario, &episodes, cores, &all)?);
    }
    let rates = |rounds: &[Round]| Figure::of(rounds.iter().map(|r| r.episodes_per_s).collect());
    let cpu = |rounds: &[Round]| {
        let cpu: Option<Vec<f64>> = rounds.iter().map(|r| r.cpu_s_per_episode).collect();
        cpu.map(Figure::of)
    };
    let speedup = one
        .iter()
        .zip(&every)
        .map(|(one, every)| every.episodes_per_s / one.episodes_per_s)
        .collect();
    Ok(SweepThroughput {
        sweep: format!(
            "{} --runs {cases} --seed 1 {}",
            manifest.scenario,
            THROUGHPUT_VARY.map(|v| format!("--vary '{v}'")).join(" ")
        ),
        episodes: episodes.len(),
        cores: all.len(),
        one_core_episodes_per_s: rates(&one),
        all_cores_episodes_per_s: rates(&every),
        speedup: Figure::of(speedup),
        one_core_cpu_s_per_episode: cpu(&one),
        all_cores_cpu_s_per_episode: cpu(&every),
    })
}

/// Runs the measurements and prints them.
pub fn run(args: Args) -> anyhow::Result<Outcome> {
    let cores = Cores::available();
    let pinned = cores.pin_last();
    let simulation = Simulation::load("default", &[])?;
    let rendered = Simulation::load("rendered", &[])?;
    let (options, cases, rounds) = if args.quick {
        (BenchOptions::QUICK, 4, 1)
    } else {
        (BenchOptions::FULL, 48, 3)
    };
    let report = Report {
        simulator: bench::measure(&simulation, &rendered, &options, pinned)?,
        sweep: sweep_throughput(&cores, cases, rounds)?,
    };
    if args.json {
        print_line(serde_json::to_string_pretty(&report)?)?;
    } else {
        print_line(table(&report))?;
    }
    Ok(Outcome::Success)
}

fn cell(f: &Figure, digits: usize) -> String {
    format!(
        "{:.digits$} ({:.digits$}-{:.digits$}, IQR {:.digits$}-{:.digits$})",
        f.median, f.min, f.max, f.q1, f.q3
    )
}

/// The report as the README's speed table (markdown).
fn table(report: &Report) -> String {
    let r = &report.simulator;
    let m = &r.machine;
    let load = m.load_average.map_or("unknown".into(), |[a, b, c]| {
        format!("{a:.2} {b:.2} {c:.2}")
    });
    let pinned = m.pinned_core.map_or("not pinned (one thread)".into(), |c| {
        format!("pinned to core {c}")
    });
    let mut out = format!(
        "machine: {}, {} cores, load average at start {load}, {pinned}\n\
         scenario `{}`: physics {} Hz, {} physics steps per tick; \
         each figure: median (min-max, IQR) of {} repeats\n\n\
         | what | median (min-max, IQR) |\n| --- | --- |\n",
        m.cpu, m.cores, r.scenario, r.physics_rate_hz, r.steps_per_tick, r.physics_step_us.repeats,
    );
    // (what, figure, decimals), in the README's order.
    let mut rows: Vec<(String, &Figure, usize)> = vec![
        ("physics step of the arm alone, us".into(), &r.physics_step_us, 2),
        (
            format!(
                "one closed-loop tick ({} physics steps, vision, law, IK), us; every tick of {} run(s)",
                r.steps_per_tick, r.real_time_factor.repeats
            ),
            &r.closed_loop_tick_us,
            1,
        ),
    ];
    for v in &r.vision {
        rows.push((
            format!("vision: tracker update, confirmed, {} points, us", v.points),
            &v.update_us,
            2,
        ));
        rows.push((
            format!("vision: first-frame estimate, {} points, us", v.points),
            &v.first_frame_us,
            2,
        ));
    }
    let t = &report.sweep;
    rows.extend([
        (
            "IK tick (FK, Jacobian, damped solve, limits), us".into(),
            &r.ik_tick_us,
            2,
        ),
        (
            format!(
                "real-time factor of `{}`, headless, one run each",
                r.scenario
            ),
            &r.real_time_factor,
            1,
        ),
        (
            format!(
                "render plus detect, one 640x480 frame of `{}` at its desired pose, ms",
                r.rendered_scenario
            ),
            &r.render_and_detect_ms,
            2,
        ),
        (
            format!(
                "real-time factor of `{}` (render, noise, detect every frame), one run each",
                r.rendered_scenario
            ),
            &r.rendered_real_time_factor,
            2,
        ),
        (
            format!(
                "sweep, episodes/s on 1 core (`servo sweep {}`: {} episodes a round)",
                t.sweep, t.episodes
            ),
            &t.one_core_episodes_per_s,
            2,
        ),
        (
            format!("sweep, episodes/s on all {} cores", t.cores),
            &t.all_cores_episodes_per_s,
            2,
        ),
        (
            format!("sweep speedup, {} cores against 1 (per round)", t.cores),
            &t.speedup,
            2,
        ),
    ]);
    if let (Some(one), Some(all)) = (
        &t.one_core_cpu_s_per_episode,
        &t.all_cores_cpu_s_per_episode,
    ) {
        rows.push(("sweep, CPU s per episode on 1 core".into(), one, 3));
        rows.push((
            format!("sweep, CPU s per episode on all {} cores", t.cores),
            all,
            3,
        ));
    }
    for (what, figure, digits) in rows {
        out.push_str(&format!("| {what} | {} |\n", cell(figure, digits)));
    }
    out
}
