//! `servo scenario check|print SCENARIO [--set key.path=value ...]`,
//! `servo scenario list`, `servo scenario export NAME DIR`.

use clap::{Args, Subcommand};

use crate::output::print_line;
use crate::{BadInput, Outcome};

/// Validate or print a scenario (a shipped name or a path to a TOML file).
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    #[command(subcommand)]
    pub action: ScenarioAction,
}

#[derive(Debug, Subcommand)]
pub enum ScenarioAction {
    /// Validate a scenario (schema, ranges, the robot file and its joints); prints `ok` or the error.
    Check(ScenarioTarget),
    /// Print the fully resolved scenario (every default filled in) as TOML.
    Print(ScenarioTarget),
    /// List the shipped scenarios.
    List,
    /// Write a shipped scenario, its base scenarios and its robot into DIR for
    /// editing; `servo run DIR/NAME.toml` then runs what `servo run NAME` runs.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// A shipped scenario name (see `servo scenario list`).
    pub name: String,
    /// The directory to write into (created if needed); existing files with
    /// other contents are left alone and make the export fail.
    pub dir: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct ScenarioTarget {
    /// A shipped scenario name (see `servo scenario list`) or a path to a TOML file.
    pub scenario: String,
    /// Override a key: a dotted TOML path and a TOML value, e.g. `--set camera.noise_px=0.0`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

pub fn run(args: ScenarioArgs) -> anyhow::Result<Outcome> {
    match args.action {
        ScenarioAction::Check(target) => {
            let loaded = load_checked(&target.scenario, &target.overrides)?;
            let config = &loaded.config;
            let mut lines = vec![format!(
                "ok: scenario `{}` ({} s, controller {}, {} mode)",
                config.name,
                config.duration_s,
                config.controller.name(),
                match config.mode {
                    servo_sim::scenario::Mode::Dynamic => "dynamic",
                    servo_sim::scenario::Mode::Torque => "torque",
                    servo_sim::scenario::Mode::Kinematic => "kinematic",
                }
            )];
            if let servo_sim::scenario::Law::Robust(law) = &config.controller.law {
                let gains = law.config().gains;
                lines.push(format!(
                    "  robust law: k_v = {:.6}, k_w = {:.6}, k_n1 = {:.6} ({}), lambda_0 = {:.6} /s\n  gain check: {}",
                    gains.k_v,
                    gains.k_w,
                    gains.k_n1,
                    if config.controller.certified_gains { "certified" } else { "given" },
                    law.certificate().lambda_0,
                    law.certificate().coverage
                ));
            }
            lines.extend(config.warnings.iter().map(|w| format!("  warning: {w}")));
            print_line(lines.join("\n"))?;
        }
        ScenarioAction::Print(target) => {
            let loaded = load_checked(&target.scenario, &target.overrides)?;
            print_line(loaded.scenario.to_toml().trim_end())?;
        }
        ScenarioAction::List => {
            print_line(servo_sim::scenario::shipped_names().join("\n"))?;
        }
        ScenarioAction::Export(args) => {
            let written =
                servo_sim::scenario::export(&args.name, &args.dir).map_err(BadInput::new)?;
            let mut lines = vec![format!(
                "wrote {} (run it with `servo run {}`):",
                args.name,
                written[0].display()
            )];
            lines.extend(written.iter().map(|path| format!("  {}", path.display())));
            print_line(lines.join("\n"))?;
        }
    }
    Ok(Outcome::Success)
}

/// Loads, overrides and validates a scenario, including everything that needs
/// the robot file (chain, joint counts, limits, reachable placements) and the
/// controller's gain check; every failure is bad input (exit 2).
pub fn load_checked(
    scenario: &str,
    overrides: &[String],
) -> anyhow::Result<servo_sim::LoadedScenario> {
    let simulation = servo_sim::Simulation::load(scenario, overrides).map_err(BadInput::new)?;
    simulation.controller().map_err(BadInput::new)?;
    Ok(simulation.loaded().clone())
}
