//! `qpick bench-realtime`: the servo loop in realtime mode while training runs on the same
//! cores. Starts `qpick train` with a realtime config, listens to the deployment with the
//! profiler for the given duration, stops the training, and reports tick jitter, missed
//! ticks and commands that missed their tick. A benchmark, not a test: figures, no verdict.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::{ClockMode, Config};
use serde::Serialize;

use crate::profile::{profile, ProfileReport, StageReport};
use crate::train::SessionPaths;

/// How long the training may take to start moving the arm.
const START_TIMEOUT: Duration = Duration::from_secs(180);

#[derive(Debug, Clone, Serialize)]
pub struct RealtimeBenchReport {
    pub config: String,
    pub servo_rate_hz: f64,
    pub duration_s: f64,
    /// Training iterations completed while listening.
    pub iterations: u64,
    /// The robot's clock: |interval between two ticks' starts − period|.
    pub tick_jitter_p50_us: f64,
    pub tick_jitter_p99_us: f64,
    pub tick_jitter_max_us: f64,
    /// The same between two states' publications: the tick's own work (on the simulator,
    /// physics and any render or reset that delayed the tick) included.
    pub state_publish_jitter_p50_us: f64,
    pub state_publish_jitter_p99_us: f64,
    pub state_publish_jitter_max_us: f64,
    /// Robot ticks the profiler saw skipped (the robot's clock missed them).
    pub missed_ticks: u64,
    /// Commands judged (each one's tick seen) and those applied after their tick.
    pub commands: u64,
    pub late_commands: u64,
    pub late_fraction: f64,
    /// The controller's servo loop: robot state of tick T − 1 published → command for T sent.
    pub state_to_command_p50_us: f64,
    pub state_to_command_p99_us: f64,
    pub state_to_command_max_us: f64,
    pub profile: ProfileReport,
}

/// Runs the benchmark; `session` keeps the training session (a temporary one otherwise).
pub fn bench_realtime(
    config_path: &Path,
    duration: Duration,
    session: Option<&Path>,
) -> Result<RealtimeBenchReport> {
    let config = Config::load(config_path)?;
    if config.clock.mode != ClockMode::Realtime {
        bail!(
            "{}: clock.mode is {:?}; the realtime benchmark needs clock.mode = \"realtime\"",
            config_path.display(),
            config.clock.mode
        );
    }
    let temporary = session.is_none();
    let dir: PathBuf = session.map(Path::to_path_buf).unwrap_or_else(|| {
        std::env::temp_dir().join(format!("qpick-bench-realtime-{}", std::process::id()))
    });
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let paths = SessionPaths::new(&dir)?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["train", "--quiet", "--iterations", "1000000", "--config"])
        .arg(config_path)
        .arg("--session")
        .arg(&paths.dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start qpick train for the realtime benchmark")?;
    let result = listen(&paths, &mut child, duration);
    // SIGINT: the supervisor stops its processes in order.
    ipc_types::process::interrupt_child(&mut child, Duration::from_secs(30));
    let (prefix_config, before, report) = result?;
    let after = transitions(&paths);
    if temporary {
        let _ = std::fs::remove_dir_all(&paths.dir);
    }
    let row = |name: &str| -> Result<&StageReport> {
        report
            .servo
            .iter()
            .find(|r| r.stage == name)
            .with_context(|| format!("profile report lacks the {name} row"))
    };
    let jitter = row("servo_tick_jitter")?;
    let publish_jitter = row("servo_state_publish_jitter")?;
    let period = row("servo_tick_period")?;
    let late = row("servo_commands_late")?;
    let reaction = row("servo_state_to_command")?;
    let us = |ms: f64| ms * 1e3;
    Ok(RealtimeBenchReport {
        config: config_path.display().to_string(),
        servo_rate_hz: prefix_config.clock.servo_rate_hz,
        duration_s: report.duration_s,
        iterations: after.saturating_sub(before),
        tick_jitter_p50_us: us(jitter.p50_ms),
        tick_jitter_p99_us: us(jitter.p99_ms),
        tick_jitter_max_us: us(jitter.max_ms),
        state_publish_jitter_p50_us: us(publish_jitter.p50_ms),
        state_publish_jitter_p99_us: us(publish_jitter.p99_ms),
        state_publish_jitter_max_us: us(publish_jitter.max_ms),
        missed_ticks: period.dropped,
        commands: late.count,
        late_commands: late.late,
        late_fraction: if late.count == 0 {
            0.0
        } else {
            late.late as f64 / late.count as f64
        },
        state_to_command_p50_us: us(reaction.p50_ms),
        state_to_command_p99_us: us(reaction.p99_ms),
        state_to_command_max_us: us(reaction.max_ms),
        profile: report,
    })
}

/// Waits for the training to move the arm, then profiles its deployment for `duration`.
fn listen(
    paths: &SessionPaths,
    child: &mut Child,
    duration: Duration,
) -> Result<(Config, u64, ProfileReport)> {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait()? {
            bail!(
                "qpick train exited before the benchmark began ({status}); logs in {}",
                paths.logs.display()
            );
        }
        // The first transition: every process is up and the arm has moved.
        if paths.run_config.exists() && transitions(paths) > 0 {
            break;
        }
        if start.elapsed() > START_TIMEOUT {
            bail!(
                "qpick train made no transition within {START_TIMEOUT:?}; logs in {}",
                paths.logs.display()
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let config = Config::load(&paths.run_config)?;
    let before = transitions(paths);
    let report = profile(&config.deployment.prefix, duration, None)?;
    Ok((config, before, report))
}

fn transitions(paths: &SessionPaths) -> u64 {
    ipc_types::records::transition::read_transitions(&paths.transitions)
        .map_or(0, |r| r.len() as u64)
}

/// The report as a table.
pub fn format_report(r: &RealtimeBenchReport) -> String {
    format!(
        "realtime servo at {:.0} Hz for {:.0} s while training ({} iterations), {}\n\
         robot tick jitter        p50 {:.1} us   p99 {:.1} us   max {:.1} us\n\
         state publish jitter     p50 {:.1} us   p99 {:.1} us   max {:.1} us\n\
         state -> command (ctrl)  p50 {:.1} us   p99 {:.1} us   max {:.1} us\n\
         missed ticks  {}\n\
         late commands {} of {} ({:.3} %)\n",
        r.servo_rate_hz,
        r.duration_s,
        r.iterations,
        r.config,
        r.tick_jitter_p50_us,
        r.tick_jitter_p99_us,
        r.tick_jitter_max_us,
        r.state_publish_jitter_p50_us,
        r.state_publish_jitter_p99_us,
        r.state_publish_jitter_max_us,
        r.state_to_command_p50_us,
        r.state_to_command_p99_us,
        r.state_to_command_max_us,
        r.missed_ticks,
        r.late_commands,
        r.commands,
        100.0 * r.late_fraction,
    )
}
