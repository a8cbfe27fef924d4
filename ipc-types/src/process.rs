//! The shared start-up of every process binary: `NAME --config <path> [--prefix <p>]`,
//! `tracing` to stderr filtered by `RUST_LOG`, and a non-zero exit naming the error.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};

use crate::config::Config;

/// The parsed command line of a process binary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProcessArgs {
    pub config: Option<PathBuf>,
    pub prefix: Option<String>,
    pub help: bool,
}

impl ProcessArgs {
    pub fn parse(
        name: &str,
        args: impl IntoIterator<Item = String>,
    ) -> anyhow::Result<ProcessArgs> {
        let mut out = ProcessArgs::default();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--config" => out.config = Some(it.next().context("--config needs a path")?.into()),
                "--prefix" => out.prefix = Some(it.next().context("--prefix needs a value")?),
                "-h" | "--help" => out.help = true,
                other => bail!(
                    "unknown argument {other:?}; usage: {name} --config <path> [--prefix <p>]"
                ),
            }
        }
        Ok(out)
    }

    /// The config named by `--config` (defaults when absent), with `--prefix` applied.
    pub fn load_config(&self) -> anyhow::Result<Config> {
        let mut config = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        if let Some(p) = &self.prefix {
            crate::services::validate_prefix(p)?;
            config.deployment.prefix = p.clone();
        }
        Ok(config)
    }
}

/// What every qpick binary does first: the heap keeps freed memory ([`crate::heap`]) and
/// logs go to stderr, filtered by `RUST_LOG` or else at `default_level`.
pub fn start(default_level: &str) {
    crate::heap::keep_freed_memory();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level)),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// Runs a process binary: logging, arguments, config, then `run`; errors exit 1 with a line.
pub fn main(name: &str, run: impl FnOnce(Config) -> anyhow::Result<()>) -> ExitCode {
    start("info");
    let result = ProcessArgs::parse(name, std::env::args().skip(1)).and_then(|args| {
        if args.help {
            println!("usage: {name} --config <path> [--prefix <p>]");
            return Ok(());
        }
        run(args.load_config()?)
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{name} failed: {e:#}");
            eprintln!("{name}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Stops a child process as Ctrl-C would (SIGINT: a qpick process or supervisor stops in
/// order and keeps what it recorded), then SIGKILL if it outlives `grace`.
pub fn interrupt_child(child: &mut std::process::Child, grace: std::time::Duration) {
    // SAFETY: kill(2) on our own child's pid; no memory is touched.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let deadline = std::time::Instant::now() + grace;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_parse_and_bad_ones_are_named() {
        let a = ProcessArgs::parse(
            "x",
            [
                "--config".into(),
                "c.toml".into(),
                "--prefix".into(),
                "p1".into(),
            ],
        )
        .unwrap();
        assert_eq!(a.config, Some(PathBuf::from("c.toml")));
        assert!(a.load_config().unwrap_err().to_string().contains("c.toml"));
        let err = ProcessArgs::parse("x", ["--bogus".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("--bogus") && err.contains("usage: x"), "{err}");
        assert!(ProcessArgs::parse("x", ["--config".into()]).is_err());
        let bad_prefix = ProcessArgs {
            prefix: Some("a/b".into()),
            ..Default::default()
        };
        assert!(bad_prefix.load_config().is_err());
    }
}
