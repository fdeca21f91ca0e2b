//! `servo bench [--json] [--quick]`: the speed figures of `servo_sim::bench`
//! for the `default` scenario, measured on one pinned thread, printed beside
//! the machine they were measured on.

use clap::Args as ClapArgs;
use servo_sim::bench::{self, BenchOptions, BenchReport, Figure};
use servo_sim::Simulation;

use crate::output::print_line;
use crate::Outcome;

/// Measure the simulator's speed: medians over repeats, with their spread.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Print the report as one JSON object (`servo.bench/1`) on stdout, and nothing else.
    #[arg(long)]
    pub json: bool,
    /// A smoke measurement in seconds (3 short repeats, one run), for CI.
    #[arg(long)]
    pub quick: bool,
}

/// Runs the measurements and prints them.
pub fn run(args: Args) -> anyhow::Result<Outcome> {
    let pinned = bench::pin_to_one_core();
    let simulation = Simulation::load("default", &[])?;
    let options = if args.quick {
        BenchOptions::QUICK
    } else {
        BenchOptions::FULL
    };
    let report = bench::measure(&simulation, &options, pinned)?;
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
fn table(r: &BenchReport) -> String {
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
    let mut row = |what: String, value: String| out.push_str(&format!("| {what} | {value} |\n"));
    row(
        "physics step of the arm alone, us".into(),
        cell(&r.physics_step_us, 2),
    );
    row(
        format!(
            "one closed-loop tick ({} physics steps, vision, law, IK), us; every tick of {} run(s)",
            r.steps_per_tick, r.real_time_factor.repeats
        ),
        cell(&r.closed_loop_tick_us, 1),
    );
    for v in &r.vision {
        row(
            format!("vision: tracker update, confirmed, {} points, us", v.points),
            cell(&v.update_us, 2),
        );
        row(
            format!("vision: first-frame estimate, {} points, us", v.points),
            cell(&v.first_frame_us, 2),
        );
    }
    row(
        "IK tick (FK, Jacobian, damped solve, limits), us".into(),
        cell(&r.ik_tick_us, 2),
    );
    row(
        format!(
            "real-time factor of `{}`, headless, one run each",
            r.scenario
        ),
        cell(&r.real_time_factor, 1),
    );
    out
}
