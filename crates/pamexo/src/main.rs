//! `pamexo`: simulate, identify and control joints driven by pneumatic artificial muscles.
//!
//! A thin layer over the library crates: argument parsing, file output and exit codes
//! (0 success, 1 failure of a run, 2 bad input or usage; sessions: 4 a limit breached, 5 the
//! link to the device failed, 128 + signal when interrupted).

mod cleanup;
mod console;
mod fmu;
mod hardware;
mod identify;
mod output;
mod plot;
mod profile;
mod reproduce;
mod serve;
mod simulate;
mod sweep;
mod therapy;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Exit code of bad input (a scenario, a data file, an argument).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code of a run that failed (an integrator failure, an I/O error while writing).
pub const EXIT_FAILURE: u8 = 1;
/// Exit code of a session in which a limit was breached (not excused by a spasm).
pub const EXIT_BREACH: u8 = 4;
/// Exit code of a session that ended because the link to its device failed (no breach).
pub const EXIT_LINK: u8 = 5;
/// Exit code of a session whose log could not be written (a full disk, an I/O error, a vanished
/// folder): it tripped on the failed write and held the safe state (no breach).
pub const EXIT_WRITE: u8 = 6;

#[derive(Debug, Parser)]
#[command(
    name = "pamexo",
    version,
    about = "Simulate, identify and control PAM-driven joints (the wrist exoskeleton of the paper and beyond)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a scenario file or a built-in preset; write a CSV trace and a JSON summary.
    Simulate(simulate::Args),
    /// Export a scenario as an FMI 2.0 co-simulation FMU (for FMPy, OpenModelica, Simulink).
    Fmu(fmu::Args),
    /// Run a sweep file: a design over scenario keys, metrics per run, on every core.
    Sweep(sweep::Args),
    /// Fit muscle force laws (Sarosi, Chou-Hannaford, Tondu-Lopez) to a measured force map.
    Identify(identify::Args),
    /// Reproduce the paper's Sect. 7: every experiment, figure and number, beside the paper's.
    Reproduce(reproduce::ReproduceArgs),
    /// Calibrate scenario parameters against the paper's numbers or a recorded trace.
    Calibrate(reproduce::CalibrateArgs),
    /// Figures and the moving wrist of traces (CSV or Parquet): SVG, PNG and a self-contained
    /// index.html.
    Plot(plot::Args),
    /// Plan a therapist's request for a patient: ranked, simulated settings of mode 1 or 2.
    Plan(therapy::PlanArgs),
    /// Show a patient profile's wrist: the passive moment's stiffness and fitted points, and
    /// with --out its moment maps as figures.
    Profile(profile::Args),
    /// Run a therapy protocol through the safety supervisor on the simulated plant, or on a
    /// device over Modbus/TCP (--device).
    Session(therapy::SessionArgs),
    /// The therapist's console: a local web server to plan, run, watch, stop and review
    /// supervised sessions.
    Serve(serve::Args),
    /// Index session folders written by `pamexo session` in the console's store.
    Import(serve::ImportArgs),
    /// Serve a simulated plant as a Modbus/TCP valve terminal (for `session --device`).
    DeviceSim(hardware::DeviceSimArgs),
    /// Device files (`pamexo session --device`, `pamexo device-sim --device`).
    Device {
        #[command(subcommand)]
        action: TemplateAction,
    },
    /// List the built-in presets.
    Presets,
    /// Work with one preset.
    Preset {
        #[command(subcommand)]
        action: PresetAction,
    },
    /// Therapy protocol files (`pamexo session`).
    Protocol {
        #[command(subcommand)]
        action: TemplateAction,
    },
    /// Therapist request files (`pamexo plan --target`).
    Request {
        #[command(subcommand)]
        action: TemplateAction,
    },
    /// Patient profiles (`pamexo plan --patient`, protocols).
    Patient {
        #[command(subcommand)]
        action: PatientAction,
    },
}

#[derive(Debug, Subcommand)]
enum TemplateAction {
    /// Print the complete, commented example file: a template to save and edit.
    Show,
}

#[derive(Debug, Subcommand)]
enum PatientAction {
    /// Print a built-in profile as a commented file (passive, stiff, healthy).
    Show {
        /// Profile name.
        #[arg(default_value = "passive")]
        name: String,
    },
}

#[derive(Debug, Subcommand)]
enum PresetAction {
    /// Print the complete, commented scenario file of a preset.
    Show {
        /// Preset name (see `pamexo presets`).
        name: String,
    },
}

/// An error with its exit code.
#[derive(Debug)]
pub struct Failure {
    code: u8,
    message: String,
}

impl From<pamexo_console::Error> for Failure {
    fn from(e: pamexo_console::Error) -> Self {
        if e.is_input() {
            Failure::input(e.message)
        } else {
            Failure::run(e.message)
        }
    }
}

impl Failure {
    /// Bad input: exit code 2.
    pub fn input(message: impl std::fmt::Display) -> Self {
        Failure {
            code: EXIT_BAD_INPUT,
            message: message.to_string(),
        }
    }

    /// A failed run: exit code 1.
    pub fn run(message: impl std::fmt::Display) -> Self {
        Failure {
            code: EXIT_FAILURE,
            message: message.to_string(),
        }
    }

    /// Any exit code with its message.
    pub fn code(code: u8, message: impl std::fmt::Display) -> Self {
        Failure {
            code,
            message: message.to_string(),
        }
    }
}

/// The command line. `pamexo simulate …` is parsed against its own arguments alone: building
/// the whole tree of subcommands costs as much as a short run's parse and compile (about
/// 0.5 ms). The arguments are the same type, so what it accepts is what the tree accepts; help,
/// versions and every refusal come from the whole tree, so their texts are the same too.
fn parse_cli(args: Vec<std::ffi::OsString>) -> Result<Cli, clap::Error> {
    use clap::{Args, FromArgMatches};
    if args.get(1).is_some_and(|a| a == "simulate") {
        let sub = simulate::Args::augment_args(clap::Command::new("simulate"));
        if let Ok(args) = sub
            .try_get_matches_from(&args[1..])
            .and_then(|m| simulate::Args::from_arg_matches(&m))
        {
            return Ok(Cli {
                command: Command::Simulate(args),
            });
        }
    }
    Cli::try_parse_from(args)
}

fn main() -> ExitCode {
    let cli = match parse_cli(std::env::args_os().collect()) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    // a session and a sweep handle their own signals (the safe state; the finished rows)
    if !matches!(
        cli.command,
        Command::Session(_) | Command::Sweep(_) | Command::DeviceSim(_) | Command::Serve(_)
    ) {
        if let Err(e) = cleanup::install() {
            crate::console::note!("error: cannot install the signal handler: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    }
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Fmu(args) => fmu::run(&args),
        Command::Identify(args) => identify::run(&args),
        Command::Reproduce(args) => reproduce::reproduce(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Plan(args) => therapy::plan_command(&args),
        Command::Profile(args) => profile::run(&args),
        Command::Session(args) => therapy::session_command(&args),
        Command::DeviceSim(args) => hardware::device_sim(&args),
        Command::Serve(args) => serve::serve_command(&args),
        Command::Import(args) => serve::import_command(&args),
        Command::Device {
            action: TemplateAction::Show,
        } => console::stdout(pamexo_hil::device::EXAMPLE_DEVICE),
        Command::Calibrate(args) => reproduce::calibrate_command(&args),
        Command::Presets => {
            let lines: String = pamexo_scenario::presets::names()
                .iter()
                .map(|name| {
                    format!(
                        "{name:<26} {}\n",
                        pamexo_scenario::presets::description(name).unwrap_or("")
                    )
                })
                .collect();
            console::stdout(&lines)
        }
        Command::Preset {
            action: PresetAction::Show { name },
        } => match pamexo_scenario::presets::text(&name) {
            Some(text) => console::stdout(&text),
            None => Err(Failure::input(format!(
                "no preset named {name:?}; presets: {}",
                pamexo_scenario::presets::names().join(", ")
            ))),
        },
        Command::Protocol {
            action: TemplateAction::Show,
        } => console::stdout(pamexo_therapy::session::EXAMPLE_PROTOCOL),
        Command::Request {
            action: TemplateAction::Show,
        } => console::stdout(pamexo_therapy::planner::EXAMPLE_REQUEST),
        Command::Patient {
            action: PatientAction::Show { name },
        } => match pamexo_therapy::profile::builtin(&name) {
            Some(text) => console::stdout(text),
            None => Err(Failure::input(format!(
                "no built-in profile named {name:?}; profiles: {}",
                pamexo_therapy::profile::BUILTIN.join(", ")
            ))),
        },
    };
    // an interruption that is removing the temporary files ends the process itself (128 + the
    // signal), not an error that its removal caused here
    cleanup::settle();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            crate::console::note!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn both(words: &[&str]) -> (Result<Cli, String>, Result<Cli, String>) {
        let args: Vec<std::ffi::OsString> = words.iter().map(Into::into).collect();
        let whole = Cli::try_parse_from(args.clone()).map_err(|e| e.to_string());
        (parse_cli(args).map_err(|e| e.to_string()), whole)
    }

    #[test]
    fn simulate_parses_alone_as_it_does_in_the_whole_tree() {
        let cases: &[&[&str]] = &[
            &["pamexo", "simulate", "wrist-paper", "--no-trace"],
            &[
                "pamexo",
                "simulate",
                "x.toml",
                "--out",
                "t.csv",
                "--summary",
                "s.json",
                "--force",
            ],
            &[
                "pamexo",
                "simulate",
                "x.toml",
                "--out=t.parquet",
                "--set",
                "a=1",
                "--set",
                "b=\"c\"",
            ],
            &["pamexo", "simulate", "x.toml", "--plot", "d", "--no-trace"],
        ];
        for words in cases {
            let (fast, whole) = both(words);
            let (Ok(fast), Ok(whole)) = (fast, whole) else {
                panic!("{words:?} should parse");
            };
            assert_eq!(format!("{fast:?}"), format!("{whole:?}"), "{words:?}");
        }
        // refusals and help: the whole tree's own texts
        let bad: &[&[&str]] = &[
            &["pamexo", "simulate"],
            &["pamexo", "simulate", "x.toml"],
            &["pamexo", "simulate", "x.toml", "--no-trace", "--bogus"],
            &["pamexo", "simulate", "--help"],
            &["pamexo", "simulate", "x.toml", "--no-trace", "--set"],
        ];
        for words in bad {
            let (fast, whole) = both(words);
            assert!(fast.is_err() && whole.is_err(), "{words:?}");
            assert_eq!(fast.err(), whole.err(), "{words:?}");
        }
    }
}
