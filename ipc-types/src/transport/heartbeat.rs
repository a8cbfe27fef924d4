//! The heartbeat: liveness and readiness on `health/heartbeat`, beaten by its own thread so
//! that long computation does not look like a hang, yet tied to the main loop's progress so
//! that a real hang stops it.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::bus::Bus;
use super::{ice, TransportError};
use crate::messages::{process_state, Heartbeat, ProcessKind};
use crate::services;
use crate::time::monotonic_ns;

impl Bus {
    /// Starts the heartbeat of `process`, beating every `period` on its own thread.
    pub fn start_heartbeat(
        &self,
        process: ProcessKind,
        period: Duration,
    ) -> Result<HeartbeatHandle, TransportError> {
        let outbox = self.outbox::<Heartbeat>(&services::HEARTBEAT)?;
        let shared = Arc::new(HeartbeatShared {
            state: AtomicU32::new(process_state::STARTING),
            handled: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            last_progress_ns: AtomicU64::new(monotonic_ns()),
            stall_limit_ns: AtomicU64::new(0),
            hang_at_ns: AtomicU64::new(0),
        });
        let thread_shared = Arc::clone(&shared);
        let _ = self.liveness.set(Arc::clone(&shared));
        let pid = std::process::id();
        let thread = std::thread::Builder::new()
            .name("heartbeat".into())
            .spawn(move || {
                let mut seq = 0u64;
                while !thread_shared.stop.load(Ordering::Relaxed) {
                    // A watched main loop that made no progress within its limit is hung:
                    // stop beating so that the supervisor kills and restarts the process.
                    let limit = thread_shared.stall_limit_ns.load(Ordering::Relaxed);
                    let since = monotonic_ns()
                        .saturating_sub(thread_shared.last_progress_ns.load(Ordering::Relaxed));
                    if limit == 0 || since <= limit {
                        let beat = Heartbeat {
                            process: process as u32,
                            pid,
                            seq,
                            stamp_ns: monotonic_ns(),
                            state: thread_shared.state.load(Ordering::Relaxed),
                            handled: thread_shared.handled.load(Ordering::Relaxed),
                            ..Default::default()
                        };
                        if let Err(e) = outbox.send(beat) {
                            tracing::warn!("heartbeat not sent: {e}");
                        }
                        seq += 1;
                    }
                    std::thread::sleep(period);
                }
                let _ = outbox.send(Heartbeat {
                    process: process as u32,
                    pid,
                    seq,
                    stamp_ns: monotonic_ns(),
                    state: process_state::STOPPING,
                    handled: thread_shared.handled.load(Ordering::Relaxed),
                    ..Default::default()
                });
            })
            .map_err(|e| ice("heartbeat thread", "health/heartbeat", e))?;
        Ok(HeartbeatHandle {
            shared,
            thread: Some(thread),
        })
    }
}

pub(super) struct HeartbeatShared {
    state: AtomicU32,
    handled: AtomicU64,
    stop: AtomicBool,
    /// Last [`HeartbeatHandle::progress`] of the main loop (monotonic ns).
    last_progress_ns: AtomicU64,
    /// 0: the main loop is not watched.
    stall_limit_ns: AtomicU64,
    /// Test-only: the main loop hangs at its first progress after this time (0: never).
    hang_at_ns: AtomicU64,
}

impl HeartbeatShared {
    pub(super) fn progress(&self) {
        let now = monotonic_ns();
        let hang_at = self.hang_at_ns.load(Ordering::Relaxed);
        if hang_at != 0 && now >= hang_at {
            tracing::warn!("testing.hang: the main loop hangs now (test-only knob)");
            loop {
                std::thread::sleep(Duration::from_secs(3600));
            }
        }
        self.last_progress_ns.store(now, Ordering::Relaxed);
    }
}

/// Controls a running heartbeat; stops it on drop.
pub struct HeartbeatHandle {
    shared: Arc<HeartbeatShared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl HeartbeatHandle {
    /// Reports the process ready (the supervisor waits for this).
    pub fn set_ready(&self) {
        self.shared
            .state
            .store(process_state::READY, Ordering::Relaxed);
    }

    /// Counts one handled message (frame, heightmap, tick, ...).
    pub fn count_handled(&self) {
        self.shared.handled.fetch_add(1, Ordering::Relaxed);
    }

    /// Ties the heartbeat to the main loop: from now on it beats only while the loop calls
    /// [`HeartbeatHandle::progress`] at least every `stall_limit` (the longest legitimate step;
    /// the heartbeat thread keeps beating during one). `simulated_hang_after` (a test-only
    /// config knob) makes the loop hang for good that long after this call.
    pub fn watch_main_loop(&self, stall_limit: Duration, simulated_hang_after: Option<Duration>) {
        let now = monotonic_ns();
        self.shared.last_progress_ns.store(now, Ordering::Relaxed);
        self.shared
            .stall_limit_ns
            .store(stall_limit.as_nanos().max(1) as u64, Ordering::Relaxed);
        if let Some(after) = simulated_hang_after {
            self.shared
                .hang_at_ns
                .store(now + after.as_nanos() as u64, Ordering::Relaxed);
        }
    }

    /// The main loop is alive (call once per iteration, wake-ups included).
    pub fn progress(&self) {
        self.shared.progress();
    }
}

impl Drop for HeartbeatHandle {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
