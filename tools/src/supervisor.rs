//! The supervisor behind `qpick run`: starts the processes in dependency order, waits for each
//! to report ready, watches exits and heartbeats, restarts per policy, and stops everything in
//! reverse order on Ctrl-C.

use ipc_types::Receive;
use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::{Config, RestartPolicy};
use ipc_types::messages::{process_state, Heartbeat, ProcessKind};
use ipc_types::services;
use ipc_types::transport::{self, Bus, Inbox};

/// What to start and how.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    pub config_path: PathBuf,
    pub config: Config,
    /// Processes left out so that an external driver can take their place.
    pub external: Vec<ProcessKind>,
    /// When not empty, only these processes are started.
    pub only: Vec<ProcessKind>,
    /// Where the process binaries live.
    pub bin_dir: PathBuf,
    /// Where each process's log goes (`<name>.log`).
    pub log_dir: PathBuf,
    /// When this process exits with status 0 the whole deployment stops successfully
    /// (`train`, `eval`, `demo`); `None` runs until Ctrl-C.
    pub primary: Option<ProcessKind>,
}

/// Finds the directory of the process binaries: `QPICK_BIN_DIR`, else beside this executable.
pub fn default_bin_dir() -> Result<PathBuf> {
    if let Ok(dir) = std::env::var("QPICK_BIN_DIR") {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe().context("cannot locate the qpick executable")?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

struct Managed {
    kind: ProcessKind,
    child: Option<Child>,
    restarts: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
    last_beat: Instant,
    ready: bool,
}

/// Runs a deployment until Ctrl-C / SIGTERM, a fatal process death, or the primary finishing.
pub fn run(opts: &SupervisorOptions) -> Result<()> {
    run_attached(opts, &mut || Ok(()))
}

/// [`run`], calling `attach` once the prefix is claimed and before any process starts: a
/// passive subscriber (the viewer) attached there sees the deployment's first message.
pub fn run_attached(
    opts: &SupervisorOptions,
    attach: &mut dyn FnMut() -> Result<()>,
) -> Result<()> {
    let prefix = opts.config.deployment.prefix.clone();
    // Live nodes named like a process we would start (or another supervisor) mean a second
    // deployment on this prefix; an external driver (e.g. `--external sim-server`) may be up.
    let ours: Vec<&str> = ProcessKind::ALL
        .into_iter()
        .filter(|k| !opts.external.contains(k))
        .filter(|k| opts.only.is_empty() || opts.only.contains(k))
        .map(ProcessKind::name)
        .chain(["supervisor"])
        .collect();
    let in_use_now = || -> Result<Vec<String>> {
        Ok(transport::alive_nodes(&prefix)?
            .into_iter()
            .filter(|n| ours.contains(&n.as_str()))
            .collect())
    };
    // Processes of a deployment that was just killed may take a moment to exit.
    let mut in_use = in_use_now()?;
    let grace = Instant::now() + Duration::from_secs(3);
    while !in_use.is_empty() && Instant::now() < grace {
        std::thread::sleep(Duration::from_millis(100));
        in_use = in_use_now()?;
    }
    if !in_use.is_empty() {
        bail!(
            "deployment prefix {prefix:?} is already in use by live processes ({}); stop them or choose another deployment.prefix",
            in_use.join(", ")
        );
    }
    // Residue of an earlier deployment that was SIGKILLed.
    if transport::alive_nodes(&prefix)?.is_empty() {
        transport::remove_deployment_residue(&prefix)?;
    }
    std::fs::create_dir_all(&opts.log_dir)
        .with_context(|| format!("cannot create log directory {}", opts.log_dir.display()))?;

    let result = {
        let bus = Bus::open(&prefix, "supervisor")?;
        let heartbeats = bus.inbox::<Heartbeat>(&services::HEARTBEAT)?;
        attach()?;
        let mut procs: Vec<Managed> = ProcessKind::ALL
            .into_iter()
            .filter(|k| !opts.external.contains(k))
            .filter(|k| opts.only.is_empty() || opts.only.contains(k))
            .map(|kind| Managed {
                kind,
                child: None,
                restarts: 0,
                backoff: Duration::from_millis(opts.config.supervisor.backoff_initial_ms),
                restart_at: None,
                last_beat: Instant::now(),
                ready: false,
            })
            .collect();
        let outcome = start_all(opts, &bus, &heartbeats, &mut procs)
            .and_then(|()| watch(opts, &bus, &heartbeats, &mut procs));
        stop_all(opts, &mut procs);
        outcome
    };
    // Every port and node of ours is dropped now (the Bus removes the per-domain residue when
    // it was the last one out).
    result
}

fn spawn(opts: &SupervisorOptions, kind: ProcessKind) -> Result<Child> {
    let binary = opts.bin_dir.join(kind.name());
    if !binary.exists() {
        bail!(
            "{} binary not found at {} (build it with `cargo build --release --workspace`, or set QPICK_BIN_DIR)",
            kind.name(),
            binary.display()
        );
    }
    let log_path = opts.log_dir.join(format!("{}.log", kind.name()));
    let log = File::options()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("cannot open log {}", log_path.display()))?;
    let log_err = log.try_clone()?;
    let mut cmd = Command::new(&binary);
    cmd.arg("--config")
        .arg(&opts.config_path)
        .arg("--prefix")
        .arg(&opts.config.deployment.prefix)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log_err);
    // SAFETY: prctl is async-signal-safe; it makes the child die with the supervisor
    // instead of living on as an orphan that holds the deployment's services.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start {}", binary.display()))?;
    tracing::info!(process = kind.name(), pid = child.id(), "started");
    Ok(child)
}

/// The last `n` lines of a process's log, for error messages.
pub fn last_log_lines(log_dir: &Path, kind: ProcessKind, n: usize) -> String {
    let path = log_dir.join(format!("{}.log", kind.name()));
    let Ok(file) = File::open(&path) else {
        return format!("  (no log at {})", path.display());
    };
    let mut tail = VecDeque::with_capacity(n);
    for line in BufReader::new(file).lines().map_while(Result::ok) {
        if tail.len() == n {
            tail.pop_front();
        }
        tail.push_back(line);
    }
    if tail.is_empty() {
        return format!("  (log {} is empty)", path.display());
    }
    tail.into_iter()
        .map(|l| format!("  | {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

fn termination_requested(bus: &Bus) -> bool {
    bus.termination_requested()
}

/// Reads all waiting heartbeats, marking processes alive and ready.
fn absorb_heartbeats(heartbeats: &Inbox<Heartbeat>, procs: &mut [Managed]) -> Result<()> {
    heartbeats.drain_events();
    while let Some(beat) = heartbeats.receive()? {
        let Some(kind) = ProcessKind::from_code(beat.process) else {
            tracing::warn!(
                code = beat.process,
                "heartbeat from an unknown process kind dropped"
            );
            continue;
        };
        for p in procs.iter_mut().filter(|p| p.kind == kind) {
            let is_current = p.child.as_ref().map(|c| c.id()) == Some(beat.pid);
            if is_current {
                p.last_beat = Instant::now();
                if beat.state == process_state::READY && !p.ready {
                    p.ready = true;
                    tracing::info!(process = kind.name(), "ready");
                }
            }
        }
    }
    Ok(())
}

fn start_one(
    opts: &SupervisorOptions,
    bus: &Bus,
    heartbeats: &Inbox<Heartbeat>,
    procs: &mut [Managed],
    index: usize,
) -> Result<()> {
    let kind = procs[index].kind;
    bus.cleanup_dead_nodes();
    procs[index].child = Some(spawn(opts, kind)?);
    procs[index].ready = false;
    procs[index].last_beat = Instant::now();
    let timeout = Duration::from_secs_f64(opts.config.supervisor.ready_timeout_s);
    let deadline = Instant::now() + timeout;
    loop {
        if termination_requested(bus) {
            bail!(
                "interrupted while waiting for {} to become ready",
                kind.name()
            );
        }
        absorb_heartbeats(heartbeats, procs)?;
        if procs[index].ready {
            return Ok(());
        }
        if let Some(child) = procs[index].child.as_mut() {
            if let Some(status) = child.try_wait()? {
                procs[index].child = None;
                bail!(
                    "{} exited during start-up ({}); its last log lines ({}):\n{}",
                    kind.name(),
                    describe(status),
                    opts.log_dir.join(format!("{}.log", kind.name())).display(),
                    last_log_lines(&opts.log_dir, kind, 20)
                );
            }
        }
        if Instant::now() > deadline {
            bail!(
                "{} did not report ready within {:.0} s (supervisor.ready_timeout_s); its last log lines ({}):\n{}",
                kind.name(),
                timeout.as_secs_f64(),
                opts.log_dir.join(format!("{}.log", kind.name())).display(),
                last_log_lines(&opts.log_dir, kind, 20)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn start_all(
    opts: &SupervisorOptions,
    bus: &Bus,
    heartbeats: &Inbox<Heartbeat>,
    procs: &mut [Managed],
) -> Result<()> {
    for i in 0..procs.len() {
        start_one(opts, bus, heartbeats, procs, i)?;
    }
    eprintln!(
        "qpick: deployment {:?} ready: {}",
        opts.config.deployment.prefix,
        procs
            .iter()
            .map(|p| format!(
                "{} (pid {})",
                p.kind.name(),
                p.child.as_ref().map_or(0, |c| c.id())
            ))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

fn watch(
    opts: &SupervisorOptions,
    bus: &Bus,
    heartbeats: &Inbox<Heartbeat>,
    procs: &mut [Managed],
) -> Result<()> {
    let sup = &opts.config.supervisor;
    let hang_timeout = Duration::from_secs_f64(sup.heartbeat_timeout_s);
    let waitset = bus.waitset()?;
    let _beats = waitset.attach_notification(heartbeats.listener())?;
    let _tick = waitset.attach_interval(Duration::from_millis(50))?;
    loop {
        let run =
            waitset.wait_and_process_once(|_| iceoryx2::prelude::CallbackProgression::Continue)?;
        use iceoryx2::waitset::WaitSetRunResult;
        if matches!(
            run,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            eprintln!(
                "qpick: stopping deployment {:?}",
                opts.config.deployment.prefix
            );
            return Ok(());
        }
        if termination_requested(bus) {
            eprintln!(
                "qpick: stopping deployment {:?}",
                opts.config.deployment.prefix
            );
            return Ok(());
        }
        absorb_heartbeats(heartbeats, procs)?;
        for i in 0..procs.len() {
            let kind = procs[i].kind;
            // A scheduled restart whose backoff has passed.
            if let Some(at) = procs[i].restart_at {
                if Instant::now() >= at {
                    procs[i].restart_at = None;
                    tracing::warn!(
                        process = kind.name(),
                        restart = procs[i].restarts,
                        "restarting"
                    );
                    if let Err(e) = start_one(opts, bus, heartbeats, procs, i) {
                        // Ctrl-C while a restarted process comes up is a clean stop.
                        if termination_requested(bus) {
                            eprintln!(
                                "qpick: stopping deployment {:?}",
                                opts.config.deployment.prefix
                            );
                            return Ok(());
                        }
                        return Err(e);
                    }
                }
                continue;
            }
            let Some(child) = procs[i].child.as_mut() else {
                continue;
            };
            let mut status = child.try_wait()?;
            if status.is_none() && procs[i].ready && procs[i].last_beat.elapsed() > hang_timeout {
                tracing::error!(
                    process = kind.name(),
                    "heartbeat silent for {:.1} s: killing it",
                    hang_timeout.as_secs_f64()
                );
                let _ = child.kill();
                status = Some(child.wait()?);
            }
            let Some(status) = status else { continue };
            procs[i].child = None;
            procs[i].ready = false;
            if Some(kind) == opts.primary && status.success() {
                eprintln!("qpick: {} finished", kind.name());
                return Ok(());
            }
            let failed = !status.success();
            let may_restart = match sup.restart {
                RestartPolicy::Never => false,
                RestartPolicy::OnFailure => failed,
                RestartPolicy::Always => true,
            };
            if !may_restart || procs[i].restarts >= sup.max_restarts {
                bail!(
                    "{} died ({}) and may not be restarted (policy {:?}, {} of {} restarts used); its last log lines:\n{}",
                    kind.name(),
                    describe(status),
                    sup.restart,
                    procs[i].restarts,
                    sup.max_restarts,
                    last_log_lines(&opts.log_dir, kind, 20)
                );
            }
            procs[i].restarts += 1;
            let delay = procs[i].backoff;
            procs[i].backoff = (delay * 2).min(Duration::from_millis(sup.backoff_max_ms));
            procs[i].restart_at = Some(Instant::now() + delay);
            eprintln!(
                "qpick: {} died ({}); restart {} of {} in {} ms",
                kind.name(),
                describe(status),
                procs[i].restarts,
                sup.max_restarts,
                delay.as_millis()
            );
        }
    }
}

/// SIGTERM in reverse start order, then SIGKILL whatever outlives the grace period.
fn stop_all(opts: &SupervisorOptions, procs: &mut [Managed]) {
    let grace = Duration::from_secs_f64(opts.config.supervisor.stop_timeout_s);
    for p in procs.iter_mut().rev() {
        let Some(child) = p.child.as_mut() else {
            continue;
        };
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + grace;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    tracing::info!(process = p.kind.name(), status = %describe(status), "stopped");
                    break;
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                _ => {
                    tracing::warn!(process = p.kind.name(), "did not stop in time: SIGKILL");
                    let _ = child.kill();
                    let _ = child.wait();
                    break;
                }
            }
        }
        p.child = None;
    }
}
