//! Argument parsing and dispatch of the `qpick` subcommands.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ipc_types::config::Config;
use ipc_types::messages::ProcessKind;

use crate::bench;
use crate::supervisor::{self, SupervisorOptions};

#[derive(Parser, Debug)]
#[command(name = "qpick", version, about = "Self-supervised UR5 pick-and-place: supervisor and tools")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Start every process of a deployment and watch it until Ctrl-C.
    Run {
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
        /// Leave this process out so that an external driver takes its place (repeatable).
        #[arg(long, value_name = "PROCESS")]
        external: Vec<String>,
        /// Start only these processes (repeatable), e.g. `--only sim-server`.
        #[arg(long, value_name = "PROCESS")]
        only: Vec<String>,
        /// Override `deployment.prefix`.
        #[arg(long)]
        prefix: Option<String>,
        /// Directory of the per-process logs (default runs/logs/<prefix>).
        #[arg(long)]
        log_dir: Option<PathBuf>,
    },
    /// Validate a config file: unknown keys and out-of-range values are named with their line.
    Check {
        #[arg(long, default_value = "configs/sim.toml")]
        config: PathBuf,
        /// Print every knob with its default value (TOML) instead of checking a file.
        #[arg(long)]
        print_defaults: bool,
    },
    /// Run the benchmark suite and print each figure beside its baseline.
    Bench {
        /// Machine-readable output.
        #[arg(long)]
        json: bool,
        /// Fewer samples (for smoke tests).
        #[arg(long)]
        quick: bool,
    },
    /// Internal: the echo process of the IPC benchmark.
    #[command(name = "__bench-echo", hide = true)]
    BenchEcho {
        #[arg(long)]
        prefix: String,
    },
}

fn parse_processes(names: &[String], flag: &str) -> Result<Vec<ProcessKind>> {
    names
        .iter()
        .map(|n| {
            ProcessKind::from_name(n).with_context(|| {
                format!(
                    "--{flag} {n:?}: unknown process; expected one of {}",
                    ProcessKind::ALL.map(|k| k.name()).join(", ")
                )
            })
        })
        .collect()
}

/// Loads a config (with `--prefix` applied), naming the file in errors.
pub fn load_config(path: &Path, prefix: Option<&str>) -> Result<Config> {
    let mut config = Config::load(path)?;
    if let Some(p) = prefix {
        ipc_types::services::validate_prefix(p)?;
        config.deployment.prefix = p.to_string();
    }
    Ok(config)
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Run {
            config,
            external,
            only,
            prefix,
            log_dir,
        } => {
            let cfg = load_config(&config, prefix.as_deref())?;
            let log_dir = log_dir.unwrap_or_else(|| PathBuf::from("runs/logs").join(&cfg.deployment.prefix));
            let opts = SupervisorOptions {
                config_path: config,
                external: parse_processes(&external, "external")?,
                only: parse_processes(&only, "only")?,
                bin_dir: supervisor::default_bin_dir()?,
                log_dir,
                primary: None,
                config: cfg,
            };
            supervisor::run(&opts)
        }
        Cmd::Check { print_defaults: true, .. } => {
            print!("{}", toml::to_string(&Config::default())?);
            Ok(())
        }
        Cmd::Check { config, .. } => {
            load_config(&config, None)?;
            println!("{}: ok", config.display());
            Ok(())
        }
        Cmd::Bench { json, quick } => {
            let rows = bench::run_suite(quick)?;
            if json {
                bench::write_json(&rows, &mut std::io::stdout())?;
            } else {
                print!("{}", bench::format_table(&rows));
            }
            Ok(())
        }
        Cmd::BenchEcho { prefix } => bench::bench_echo(&prefix),
    }
}

pub fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("qpick: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
