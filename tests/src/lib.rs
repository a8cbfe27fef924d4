//! Harness for the whole-system tests: starts the real process binaries through the real
//! supervisor (`qpick run`) on a private iceoryx2 prefix per test, and checks what they leave.
//!
//! The binaries come from `target/release` (build them with `cargo build --release
//! --workspace`; `CARGO_BIN_EXE_*` only sees binaries of the same package) or `QPICK_BIN_DIR`.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// Workspace root (the folder holding `Cargo.toml` of the workspace).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Directory of the process binaries.
pub fn bin_dir() -> PathBuf {
    std::env::var("QPICK_BIN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| workspace_root().join("target/release"))
}

/// Path of a workspace binary, with a clear error when it was not built.
pub fn binary(name: &str) -> Result<PathBuf> {
    let path = bin_dir().join(name);
    if !path.exists() {
        bail!(
            "{} not found: run `cargo build --release --workspace` before the tests (or set QPICK_BIN_DIR)",
            path.display()
        );
    }
    Ok(path)
}

/// A per-test prefix that no other test or deployment uses.
pub fn unique_prefix(test: &str) -> String {
    let clean: String = test
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(12)
        .collect();
    format!("t{clean}{}", std::process::id())
}

/// A scratch directory for one test (removed and recreated).
pub fn scratch_dir(prefix: &str) -> Result<PathBuf> {
    let dir = std::env::temp_dir().join("qpick-tests").join(prefix);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}

/// Writes `text` to a file `name` in a fresh scratch directory for `test`; returns its path.
pub fn scratch_file(test: &str, name: &str, text: &str) -> Result<PathBuf> {
    let path = scratch_dir(&unique_prefix(test))?.join(name);
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

fn merge(base: &mut toml::Value, extra: toml::Value) {
    match (base, extra) {
        (toml::Value::Table(b), toml::Value::Table(e)) => {
            for (k, v) in e {
                match b.get_mut(&k) {
                    Some(existing) if existing.is_table() && v.is_table() => merge(existing, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, e) => *b = e,
    }
}

/// Writes `configs/sim.toml` with `overrides` (TOML text) merged in and the prefix set.
pub fn write_config(dir: &Path, prefix: &str, overrides: &str) -> Result<PathBuf> {
    let shipped = workspace_root().join("configs/sim.toml");
    let text = std::fs::read_to_string(&shipped)
        .with_context(|| format!("cannot read {}", shipped.display()))?;
    let mut base: toml::Value = toml::from_str(&text).context("shipped config")?;
    let extra: toml::Value = toml::from_str(overrides).context("test overrides")?;
    merge(&mut base, extra);
    let prefix_toml: toml::Value =
        toml::from_str(&format!("[deployment]\nprefix = \"{prefix}\"\n"))?;
    merge(&mut base, prefix_toml);
    let path = dir.join("config.toml");
    std::fs::write(&path, toml::to_string(&base)?)?;
    Ok(path)
}

/// Shared-memory and iceoryx2 files whose names carry the deployment's file prefix.
pub fn ipc_residue(prefix: &str) -> Vec<String> {
    let needle = ipc_types::services::file_prefix(prefix);
    let mut found = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.is_dir() {
                stack.push(path.clone());
            }
            if e.file_name().to_string_lossy().contains(&needle) {
                found.push(path.display().to_string());
            }
        }
    }
    found
}

/// Whether a pid still names a live (non-zombie) process.
pub fn pid_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .map(|rest| rest.trim_start().starts_with('Z'))
            .unwrap_or(false),
        Err(_) => false,
    }
}

/// A deployment started through `qpick run`, stopped with SIGINT on [`Deployment::stop`] (or
/// killed on drop).
pub struct Deployment {
    pub prefix: String,
    pub dir: PathBuf,
    pub config_path: PathBuf,
    child: Option<Child>,
    stderr: Arc<Mutex<Vec<String>>>,
}

impl Deployment {
    /// Starts `qpick run` with the shipped config plus `overrides`, and waits until every
    /// process reported ready.
    pub fn start(test: &str, overrides: &str, extra_args: &[&str]) -> Result<Deployment> {
        let prefix = unique_prefix(test);
        let dir = scratch_dir(&prefix)?;
        let config_path = write_config(&dir, &prefix, overrides)?;
        let mut run = qpick_command()?;
        run.arg("run")
            .arg("--config")
            .arg(&config_path)
            .arg("--log-dir")
            .arg(dir.join("logs"))
            .args(extra_args);
        let (child, stderr) = spawn_collecting_stderr(run).context("cannot start qpick run")?;
        let mut d = Deployment {
            prefix,
            dir,
            config_path,
            child: Some(child),
            stderr,
        };
        d.wait_for_line("ready:", Duration::from_secs(180))?;
        Ok(d)
    }

    /// Everything the supervisor printed so far.
    pub fn supervisor_output(&self) -> Vec<String> {
        self.stderr.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Waits for a supervisor line containing `needle` (after any already seen with it, counting
    /// from `skip` matches).
    pub fn wait_for_nth_line(
        &mut self,
        needle: &str,
        nth: usize,
        timeout: Duration,
    ) -> Result<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let lines = self.supervisor_output();
            if let Some(line) = lines.iter().filter(|l| l.contains(needle)).nth(nth) {
                return Ok(line.clone());
            }
            if let Some(child) = self.child.as_mut() {
                if let Some(status) = child.try_wait()? {
                    bail!(
                        "qpick run exited ({status}) before printing {needle:?}:\n{}\n{}",
                        lines.join("\n"),
                        self.logs()
                    );
                }
            }
            if Instant::now() > deadline {
                bail!(
                    "no {needle:?} from qpick run within {timeout:?}:\n{}\n{}",
                    lines.join("\n"),
                    self.logs()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn wait_for_line(&mut self, needle: &str, timeout: Duration) -> Result<String> {
        self.wait_for_nth_line(needle, 0, timeout)
    }

    /// Pid of a process as the supervisor's latest "ready:" line reports it.
    pub fn pid_of(&self, process: &str) -> Option<u32> {
        ready_pid(&self.supervisor_output(), process)
    }

    /// Pids of all processes in the ready line.
    pub fn pids(&self) -> Vec<u32> {
        ["sim-server", "perception", "inference", "controller"]
            .iter()
            .filter_map(|p| self.pid_of(p))
            .collect()
    }

    /// The process logs, for failure messages.
    pub fn logs(&self) -> String {
        let mut out = String::new();
        for p in ["sim-server", "perception", "inference", "controller"] {
            let path = self.dir.join("logs").join(format!("{p}.log"));
            if let Ok(text) = std::fs::read_to_string(&path) {
                let tail: Vec<&str> = text.lines().rev().take(15).collect();
                out.push_str(&format!("--- {p} ---\n"));
                for l in tail.into_iter().rev() {
                    out.push_str(l);
                    out.push('\n');
                }
            }
        }
        out
    }

    /// [`Deployment::stop`], also returning everything the supervisor printed.
    pub fn stop_with_output(self) -> Result<(ExitStatus, Vec<String>)> {
        let stderr = Arc::clone(&self.stderr);
        let status = self.stop()?;
        std::thread::sleep(Duration::from_millis(100));
        let lines = stderr.lock().map(|s| s.clone()).unwrap_or_default();
        Ok((status, lines))
    }

    /// SIGINT to the supervisor (as Ctrl-C), then wait for it to exit.
    pub fn stop(mut self) -> Result<ExitStatus> {
        let mut child = self.child.take().context("already stopped")?;
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(status) = child.try_wait()? {
                return Ok(status);
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                bail!("qpick run did not stop within 30 s of SIGINT");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Deployment {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            ipc_types::process::interrupt_child(&mut child, Duration::from_secs(15));
        }
    }
}

/// Pid of `process` in the latest supervisor "ready:" line among `lines`.
pub fn ready_pid(lines: &[String], process: &str) -> Option<u32> {
    let line = lines.iter().rev().find(|l| l.contains("ready:"))?;
    let at = line.find(&format!("{process} (pid "))?;
    let rest = &line[at + process.len() + 6..];
    rest.split(')').next()?.trim().parse().ok()
}

/// The `qpick` binary as the tests run it: from the workspace root, finding the process
/// binaries where the tests do. Arguments are the caller's.
pub fn qpick_command() -> Result<Command> {
    let mut cmd = Command::new(binary("qpick")?);
    cmd.current_dir(workspace_root())
        .env("QPICK_BIN_DIR", bin_dir());
    Ok(cmd)
}

/// Starts `cmd` with no stdin or stdout and its stderr collected, line by line, as it comes.
pub fn spawn_collecting_stderr(mut cmd: Command) -> Result<(Child, Arc<Mutex<Vec<String>>>)> {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {cmd:?}"))?;
    let stderr = Arc::new(Mutex::new(Vec::new()));
    let pipe = child.stderr.take().context("no stderr pipe")?;
    let sink = Arc::clone(&stderr);
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if let Ok(mut s) = sink.lock() {
                s.push(line);
            }
        }
    });
    Ok((child, stderr))
}

/// Runs `qpick` with arguments, returning (status, stdout, stderr).
pub fn qpick(args: &[&str]) -> Result<(ExitStatus, String, String)> {
    let out = qpick_command()?
        .args(args)
        .output()
        .context("cannot run qpick")?;
    Ok((
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

/// How often each iteration stands in a JSON-lines log of transitions (a missing file has
/// none; a line that does not parse, such as the torn last line of a killed writer, is skipped).
pub fn iterations_in(path: &Path) -> BTreeMap<u64, usize> {
    let mut counts = BTreeMap::new();
    for line in std::fs::read_to_string(path).unwrap_or_default().lines() {
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(line) {
            *counts.entry(v["iteration"].as_u64().unwrap()).or_insert(0) += 1;
        }
    }
    counts
}

/// Asserts that `counts` (of [`iterations_in`] the log named `what`) holds iterations
/// `0..iterations`, each exactly once.
pub fn assert_each_iteration_once(counts: &BTreeMap<u64, usize>, iterations: u64, what: &str) {
    let expected: Vec<u64> = (0..iterations).collect();
    assert_eq!(
        counts.keys().copied().collect::<Vec<_>>(),
        expected,
        "iterations in {what}"
    );
    assert!(
        counts.values().all(|&n| n == 1),
        "an iteration stands twice in {what}: {counts:?}"
    );
}

/// Asserts that a command failed and that its stderr names each of `needles`.
pub fn assert_fails_naming(status: ExitStatus, stderr: &str, needles: &[&str]) {
    assert!(!status.success(), "it succeeded: {stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} not in: {stderr}");
    }
}

/// A scene file of two objects lying apart (a cube and a brick), for whole-system runs that
/// must finish quickly.
pub const TWO_OBJECTS_SCENE: &str = r#"name = "two-objects"
[[object]]
shape = "cube"
position = [0.45, -0.08, 0.03]
orientation = [0.0, 0.0, 0.2]
color = [78, 121, 167]

[[object]]
shape = "brick"
position = [0.58, 0.09, 0.03]
orientation = [0.0, 0.0, 1.1]
"#;
