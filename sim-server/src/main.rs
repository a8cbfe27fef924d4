//! `sim-server --config F [--prefix P]`

use std::path::PathBuf;

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match real_main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-server: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let mut config_path: Option<PathBuf> = None;
    let mut prefix: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--config" => {
                config_path = Some(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--config needs a path"))?
                        .into(),
                )
            }
            "--prefix" => {
                prefix = Some(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--prefix needs a value"))?,
                )
            }
            "-h" | "--help" => {
                println!("usage: sim-server --config <path> [--prefix <p>]");
                return Ok(());
            }
            other => anyhow::bail!(
                "unknown argument {other:?} (usage: sim-server --config <path> [--prefix <p>])"
            ),
        }
    }
    let mut config = match &config_path {
        Some(p) => ipc_types::Config::load(p)?,
        None => ipc_types::Config::default(),
    };
    if let Some(p) = prefix {
        ipc_types::services::validate_prefix(&p)?;
        config.deployment.prefix = p;
    }
    sim_server::run(&config)
}
