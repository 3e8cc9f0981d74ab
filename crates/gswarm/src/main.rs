//! `gswarm`, the one command-line binary of Guarded Swarms.
//!
//! It owns argument parsing, file and terminal I/O and exit codes, and nothing else: every
//! piece of behaviour lives in a library crate, so what the binary does, tests can do.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use tbcspn::Config;

#[derive(Parser)]
#[command(
    name = "gswarm",
    version,
    about = "Guarded Swarms: TB-CSPN coordination for UAV/UGV swarms"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a net over timestamped input tokens and print the timeline.
    Run(RunArgs),
    /// Check or render net files.
    Net {
        #[command(subcommand)]
        command: NetCommand,
    },
    /// List the built-in scenarios.
    Scenarios,
}

#[derive(clap::Args, Default)]
struct RunArgs {
    /// A built-in scenario on the coastal net (see `gswarm scenarios`).
    #[arg(long, conflicts_with = "events")]
    scenario: Option<String>,
    /// A net file (default: the built-in coastal net).
    #[arg(long)]
    net: Option<PathBuf>,
    /// A JSON-lines file of timestamped input tokens.
    #[arg(long)]
    events: Option<PathBuf>,
    /// Print one JSON object per event instead of the timeline.
    #[arg(long)]
    json: bool,
    /// Seed for the `random` choice policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Subcommand)]
enum NetCommand {
    /// Parse, type-check and compile a net file; print every problem with its position.
    Check { file: PathBuf },
    /// Print the net as a Graphviz graph.
    Dot { file: PathBuf },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => run(RunArgs::default()),
        Some(Command::Run(a)) => run(a),
        Some(Command::Net { command }) => net(command),
        Some(Command::Scenarios) => {
            for b in scenario::BUILTINS {
                println!("{:<24} {}", b.name, b.about);
            }
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gswarm: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn read(path: &PathBuf) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn load_net(path: &PathBuf) -> Result<netspec::NetSpec> {
    let text = read(path)?;
    netspec::parse_net(&path.display().to_string(), &text).map_err(|e| anyhow::anyhow!("{e}"))
}

fn run(a: RunArgs) -> Result<()> {
    let spec = match &a.net {
        Some(p) => load_net(p)?,
        None => scenario::coastal_net().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let mut faults: scenario::FaultPlan = &[];
    let inputs = match (&a.events, &a.scenario) {
        (Some(p), _) => read(p)?,
        (None, name) => {
            let name = name.as_deref().unwrap_or("nominal");
            match scenario::builtin(name) {
                Some(b) => {
                    faults = b.faults;
                    b.inputs.to_string()
                }
                None => {
                    let names: Vec<&str> = scenario::BUILTINS.iter().map(|b| b.name).collect();
                    bail!("unknown scenario {name:?}; built-in: {}", names.join(", "))
                }
            }
        }
    };
    let config = Config {
        seed: a.seed,
        ..Config::default()
    };
    let out = scenario::run_with_faults(&spec, &inputs, config, faults)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    if a.json {
        print!("{}", scenario::to_json_lines(&out));
    } else {
        print!("{}", scenario::render_timeline(&out));
    }
    for e in &out.input_errors {
        eprintln!("gswarm: input {e}");
    }
    Ok(())
}

fn net(c: NetCommand) -> Result<()> {
    match c {
        NetCommand::Check { file } => {
            let spec = load_net(&file)?;
            println!(
                "{}: net `{}` is valid: {} places, {} transitions",
                file.display(),
                spec.name,
                spec.places.len(),
                spec.transitions.len()
            );
            Ok(())
        }
        NetCommand::Dot { file } => {
            let spec = load_net(&file)?;
            print!("{}", netspec::to_dot(&spec));
            Ok(())
        }
    }
}
