//! How a qpick process speaks the contract over iceoryx2: one node per process, every pub-sub
//! topic paired with an event service of the same name so that receivers block in a `WaitSet`
//! instead of polling, and a heartbeat that keeps beating during long computation.

use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::messages::{process_state, Heartbeat, ProcessKind};
use crate::services::{self, Topic};
use crate::time::monotonic_ns;

/// The iceoryx2 service flavour of every qpick process. Thread-safe ports let the heartbeat
/// thread publish while the main thread computes.
pub type Svc = ipc_threadsafe::Service;

/// A transport failure, naming the operation and the service.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 {op} failed for {service}: {detail}")]
    Iceoryx {
        op: &'static str,
        service: String,
        detail: String,
    },
    #[error(transparent)]
    Prefix(#[from] services::PrefixError),
    #[error("{service}: {detail}")]
    Message { service: String, detail: String },
    /// A blocking wait ended because SIGINT or SIGTERM arrived: a request to stop, not a fault.
    #[error("{service}: wait interrupted by a termination signal")]
    Interrupted { service: String },
}

/// Blocks on `listener` for at most `timeout` (then resets its events): the one wait both inbox
/// kinds use, with a signal reported as [`TransportError::Interrupted`].
fn wait_on(
    listener: &Listener<Svc>,
    timeout: Duration,
    service: &str,
) -> Result<(), TransportError> {
    use iceoryx2::port::listener::ListenerWaitError;
    match listener.timed_wait(|_| {}, timeout) {
        Ok(_) => Ok(()),
        Err(ListenerWaitError::InterruptSignal) => Err(TransportError::Interrupted {
            service: service.to_string(),
        }),
        Err(e) => Err(ice("wait", service, e)),
    }
}

fn ice(op: &'static str, service: &str, e: impl Debug) -> TransportError {
    TransportError::Iceoryx {
        op,
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

/// The iceoryx2 configuration of a deployment: its own file prefix, so that nothing it
/// creates in /dev/shm or /tmp/iceoryx2 is shared with another deployment.
pub fn iceoryx_config(prefix: &str) -> Result<Config, TransportError> {
    services::validate_prefix(prefix)?;
    let mut config = Config::default();
    let file_prefix = services::file_prefix(prefix);
    config.global.prefix =
        FileName::new(file_prefix.as_bytes()).map_err(|e| ice("config", &file_prefix, e))?;
    Ok(config)
}

/// Names of the live iceoryx2 nodes of a deployment (empty: the prefix is free).
pub fn alive_nodes(prefix: &str) -> Result<Vec<String>, TransportError> {
    let config = iceoryx_config(prefix)?;
    let mut names = Vec::new();
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(view) = state {
            let name = view
                .details()
                .as_ref()
                .map(|d| d.name().as_str().to_string())
                .unwrap_or_else(|| "<unnamed>".into());
            names.push(name);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ice("node list", prefix, e))?;
    Ok(names)
}

/// Removes what a deployment leaves behind once all of its processes have stopped: dead nodes'
/// resources and the per-prefix global management segment (iceoryx2 keeps it by design).
/// Call only when no process of the deployment runs any more.
pub fn remove_deployment_residue(prefix: &str) -> Result<(), TransportError> {
    let config = iceoryx_config(prefix)?;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ice("node list", prefix, e))?;
    // SAFETY: the caller guarantees no process of this deployment (this iceoryx2 domain,
    // selected by its file prefix) is running.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(&config) }
        .map_err(|e| ice("remove global segment", prefix, e))?;
    Ok(())
}

/// One process's connection to a deployment: its iceoryx2 node and the prefix.
pub struct Bus {
    node: std::mem::ManuallyDrop<Node<Svc>>,
    prefix: String,
    /// iceoryx2 reports a signal once; remember it.
    terminated: AtomicBool,
    /// The heartbeat, once started: asking whether to stop is a main loop's liveness point.
    liveness: std::sync::OnceLock<Arc<HeartbeatShared>>,
}

impl Drop for Bus {
    fn drop(&mut self) {
        // SAFETY: the node is never used again after this point.
        unsafe { std::mem::ManuallyDrop::drop(&mut self.node) };
        // The last process of a deployment to leave removes what iceoryx2 keeps per domain.
        if let Ok(alive) = alive_nodes(&self.prefix) {
            if alive.is_empty() {
                let _ = remove_deployment_residue(&self.prefix);
            }
        }
    }
}

impl Bus {
    /// Creates this process's node on the deployment `prefix`. SIGINT/SIGTERM are caught by
    /// iceoryx2 and surface as [`Bus::termination_requested`] and WaitSet results.
    pub fn open(prefix: &str, node_name: &str) -> Result<Bus, TransportError> {
        let config = iceoryx_config(prefix)?;
        let name = NodeName::new(node_name).map_err(|e| ice("node name", node_name, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<Svc>()
            .map_err(|e| ice("node create", node_name, e))?;
        Ok(Bus {
            node: std::mem::ManuallyDrop::new(node),
            prefix: prefix.to_string(),
            terminated: AtomicBool::new(false),
            liveness: std::sync::OnceLock::new(),
        })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// True once SIGINT or SIGTERM arrived.
    /// Every wait slice of a main loop asks this, so it also counts as the loop's progress
    /// for [`HeartbeatHandle::watch_main_loop`].
    pub fn termination_requested(&self) -> bool {
        if let Some(shared) = self.liveness.get() {
            shared.progress();
        }
        if self.node.wait(Duration::ZERO).is_err() {
            self.terminated.store(true, Ordering::Relaxed);
        }
        self.terminated.load(Ordering::Relaxed)
    }

    /// Removes the resources of dead nodes of this deployment (after a SIGKILL).
    pub fn cleanup_dead_nodes(&self) {
        let state = self.node.try_cleanup_dead_nodes();
        tracing::debug!(?state, "cleaned up dead iceoryx2 nodes");
    }

    fn service_name(&self, topic: &Topic) -> Result<(String, ServiceName), TransportError> {
        let full = services::service_name(&self.prefix, topic);
        let name = ServiceName::new(&full).map_err(|e| ice("service name", &full, e))?;
        Ok((full, name))
    }

    fn event(
        &self,
        full: &str,
        name: &ServiceName,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
        self.node
            .service_builder(name)
            .event()
            .max_notifiers(16)
            .max_listeners(16)
            .open_or_create()
            .map_err(|e| ice("event open", full, e))
    }

    /// A publisher of fixed-size messages on `topic`.
    pub fn outbox<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: &Topic,
    ) -> Result<Outbox<T>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .open_or_create()
            .map_err(|e| ice("pub-sub open", &full, e))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| ice("publisher create", &full, e))?;
        let notifier = self
            .event(&full, &name)?
            .notifier_builder()
            .create()
            .map_err(|e| ice("notifier create", &full, e))?;
        Ok(Outbox {
            publisher,
            notifier,
            service: full,
        })
    }

    /// A subscriber of fixed-size messages on `topic`.
    pub fn inbox<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: &Topic,
    ) -> Result<Inbox<T>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .open_or_create()
            .map_err(|e| ice("pub-sub open", &full, e))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(topic.buffer)
            .create()
            .map_err(|e| ice("subscriber create", &full, e))?;
        let listener = self
            .event(&full, &name)?
            .listener_builder()
            .create()
            .map_err(|e| ice("listener create", &full, e))?;
        Ok(Inbox {
            subscriber,
            listener,
            service: full,
        })
    }

    /// A publisher of `[u8]` payloads (8-byte aligned) behind a header `H`.
    pub fn slice_outbox<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &Topic,
        initial_max_len: usize,
    ) -> Result<SliceOutbox<H>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.slice_service::<H>(topic, &full, &name)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(initial_max_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ice("publisher create", &full, e))?;
        let notifier = self
            .event(&full, &name)?
            .notifier_builder()
            .create()
            .map_err(|e| ice("notifier create", &full, e))?;
        Ok(SliceOutbox {
            publisher,
            notifier,
            service: full,
        })
    }

    /// A subscriber of `[u8]` payloads behind a header `H`.
    pub fn slice_inbox<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &Topic,
    ) -> Result<SliceInbox<H>, TransportError> {
        let (full, name) = self.service_name(topic)?;
        let service = self.slice_service::<H>(topic, &full, &name)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(topic.buffer)
            .create()
            .map_err(|e| ice("subscriber create", &full, e))?;
        let listener = self
            .event(&full, &name)?
            .listener_builder()
            .create()
            .map_err(|e| ice("listener create", &full, e))?;
        Ok(SliceInbox {
            subscriber,
            listener,
            service: full,
        })
    }

    fn slice_service<H: Debug + Copy + Default + ZeroCopySend + 'static>(
        &self,
        topic: &Topic,
        full: &str,
        name: &ServiceName,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], H>,
        TransportError,
    > {
        let alignment =
            Alignment::new(8).ok_or_else(|| ice("alignment", full, "8 is not a power of two"))?;
        self.node
            .service_builder(name)
            .publish_subscribe::<[u8]>()
            .user_header::<H>()
            .payload_alignment(alignment)
            .subscriber_max_buffer_size(topic.buffer)
            .history_size(topic.history)
            .max_publishers(topic.max_publishers)
            .max_subscribers(topic.max_subscribers)
            .open_or_create()
            .map_err(|e| ice("pub-sub open", full, e))
    }

    /// A WaitSet that returns on SIGINT/SIGTERM.
    pub fn waitset(&self) -> Result<WaitSet<Svc>, TransportError> {
        WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(|e| ice("waitset create", &self.prefix, e))
    }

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

struct HeartbeatShared {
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
    fn progress(&self) {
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

/// Sends fixed-size messages and wakes the receivers.
pub struct Outbox<T: Debug + Copy + ZeroCopySend + 'static> {
    publisher: Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    service: String,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Outbox<T> {
    pub fn send(&self, value: T) -> Result<(), TransportError> {
        self.publisher
            .send_copy(value)
            .map_err(|e| ice("send", &self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| ice("notify", &self.service, e))?;
        Ok(())
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Receives fixed-size messages; attach [`Inbox::listener`] to a WaitSet to block on it.
pub struct Inbox<T: Debug + Copy + ZeroCopySend + 'static> {
    subscriber: Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
    service: String,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Inbox<T> {
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    /// Resets the wake-up events (call after the WaitSet reported this inbox).
    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Blocks until a message may be waiting or `timeout` passes (a signal ends it with
    /// [`TransportError::Interrupted`]).
    pub fn wait_for_message(&self, timeout: Duration) -> Result<(), TransportError> {
        wait_on(&self.listener, timeout, &self.service)
    }

    /// The next message, if any.
    pub fn receive(&self) -> Result<Option<T>, TransportError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(|e| ice("receive", &self.service, e))?
            .map(|s| *s.payload()))
    }

    /// The newest waiting message, discarding older ones.
    pub fn receive_latest(&self) -> Result<Option<T>, TransportError> {
        let mut latest = None;
        while let Some(v) = self.receive()? {
            latest = Some(v);
        }
        Ok(latest)
    }

    /// Blocks until a message arrives or `timeout` passes (drains wake-ups).
    pub fn receive_timeout(&self, timeout: Duration) -> Result<Option<T>, TransportError> {
        if let Some(v) = self.receive()? {
            return Ok(Some(v));
        }
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            wait_on(&self.listener, left, &self.service)?;
            if let Some(v) = self.receive()? {
                return Ok(Some(v));
            }
        }
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Sends `[u8]` payloads behind a header.
pub struct SliceOutbox<H: Debug + Copy + Default + ZeroCopySend + 'static> {
    publisher: Publisher<Svc, [u8], H>,
    notifier: Notifier<Svc>,
    service: String,
}

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> SliceOutbox<H> {
    /// Loans `len` bytes of shared memory, lets `fill` write the header and every byte, sends.
    /// `fill` must initialise the whole slice (use [`write_bytes`]); the header is pre-set to
    /// `header`.
    pub fn send_with<E: Into<TransportError>>(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut H, &mut [MaybeUninit<u8>]) -> Result<(), E>,
    ) -> Result<(), TransportError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| ice("loan", &self.service, e))?;
        *sample.user_header_mut() = header;
        let (h, bytes) = {
            // Split borrows: the header and the payload are distinct memory.
            let h: *mut H = sample.user_header_mut();
            // SAFETY: `h` points into the sample's header, which outlives this block and does
            // not overlap the payload slice borrowed next.
            (unsafe { &mut *h }, sample.payload_mut())
        };
        fill(h, bytes).map_err(Into::into)?;
        // SAFETY: `fill`'s contract is to initialise every byte of the payload.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| ice("send", &self.service, e))?;
        self.notifier
            .notify()
            .map_err(|e| ice("notify", &self.service, e))?;
        Ok(())
    }

    /// Sends `parts` back to back; each part starts at the next multiple of 4 bytes (zero padding).
    pub fn send_parts(&self, header: H, parts: &[&[u8]]) -> Result<(), TransportError> {
        let mut len = 0usize;
        for p in parts {
            len = len.div_ceil(4) * 4 + p.len();
        }
        self.send_with::<TransportError>(header, len, |_, out| {
            let mut at = 0usize;
            for p in parts {
                let start = at.div_ceil(4) * 4;
                write_bytes(&mut out[at..start], &[0, 0, 0][..start - at]);
                write_bytes(&mut out[start..start + p.len()], p);
                at = start + p.len();
            }
            Ok(())
        })
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Copies `src` into uninitialised shared memory of the same length.
pub fn write_bytes(dst: &mut [MaybeUninit<u8>], src: &[u8]) {
    for (d, s) in dst.iter_mut().zip(src) {
        d.write(*s);
    }
}

/// Receives `[u8]` payloads behind a header, zero-copy: the sample borrows shared memory.
pub struct SliceInbox<H: Debug + Copy + Default + ZeroCopySend + 'static> {
    subscriber: Subscriber<Svc, [u8], H>,
    listener: Listener<Svc>,
    service: String,
}

/// A received slice sample: header and bytes live in shared memory until dropped.
pub type SliceSample<H> = Sample<Svc, [u8], H>;

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> SliceInbox<H> {
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Blocks until a sample may be waiting or `timeout` passes (a signal ends it with
    /// [`TransportError::Interrupted`]).
    pub fn wait_for_message(&self, timeout: Duration) -> Result<(), TransportError> {
        wait_on(&self.listener, timeout, &self.service)
    }

    pub fn receive(&self) -> Result<Option<SliceSample<H>>, TransportError> {
        self.subscriber
            .receive()
            .map_err(|e| ice("receive", &self.service, e))
    }

    /// The newest waiting sample, dropping older ones.
    pub fn receive_latest(&self) -> Result<Option<SliceSample<H>>, TransportError> {
        let mut latest = None;
        while let Some(s) = self.receive()? {
            latest = Some(s);
        }
        Ok(latest)
    }

    /// Blocks until a sample arrives or `timeout` passes.
    pub fn receive_timeout(
        &self,
        timeout: Duration,
    ) -> Result<Option<SliceSample<H>>, TransportError> {
        if let Some(s) = self.receive()? {
            return Ok(Some(s));
        }
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            wait_on(&self.listener, left, &self.service)?;
            if let Some(s) = self.receive()? {
                return Ok(Some(s));
            }
        }
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Views 4-byte-aligned bytes as f32 (payloads are 8-byte aligned, depth offsets multiples of 4).
pub fn bytes_as_f32(bytes: &[u8]) -> Result<&[f32], TransportError> {
    bytemuck::try_cast_slice(bytes).map_err(|e| TransportError::Message {
        service: "payload".into(),
        detail: format!("cannot view {} bytes as f32: {e:?}", bytes.len()),
    })
}

/// Views f32 values as bytes for sending.
pub fn f32_as_bytes(values: &[f32]) -> &[u8] {
    bytemuck::cast_slice(values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{CameraTrigger, FrameHeader};

    fn unique_prefix(tag: &str) -> String {
        format!("ut{tag}{}", std::process::id())
    }

    #[test]
    fn typed_message_round_trip_through_waitset() {
        let bus = Bus::open(&unique_prefix("a"), "unit-test").unwrap();
        let inbox = bus
            .inbox::<CameraTrigger>(&services::CAMERA_TRIGGER)
            .unwrap();
        let outbox = bus
            .outbox::<CameraTrigger>(&services::CAMERA_TRIGGER)
            .unwrap();
        outbox
            .send(CameraTrigger {
                trigger_id: 42,
                stamp_ns: 7,
            })
            .unwrap();
        let waitset = bus.waitset().unwrap();
        let guard = waitset.attach_notification(inbox.listener()).unwrap();
        let mut got = None;
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        inbox.drain_events();
                        got = inbox.receive().unwrap();
                    }
                    CallbackProgression::Continue
                },
                Duration::from_secs(2),
            )
            .unwrap();
        assert_eq!(got.map(|t| t.trigger_id), Some(42));
    }

    #[test]
    fn slice_parts_are_aligned_and_intact() {
        let bus = Bus::open(&unique_prefix("b"), "unit-test").unwrap();
        let inbox = bus
            .slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)
            .unwrap();
        let outbox = bus
            .slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, 64)
            .unwrap();
        let depth = [1.5f32, 2.5, -0.0];
        let header = FrameHeader {
            frame_id: 9,
            ..Default::default()
        };
        outbox
            .send_parts(header, &[&[1, 2, 3, 4, 5], f32_as_bytes(&depth)])
            .unwrap();
        let sample = inbox
            .receive_timeout(Duration::from_secs(2))
            .unwrap()
            .unwrap();
        assert_eq!(sample.user_header().frame_id, 9);
        let bytes = sample.payload();
        assert_eq!(bytes.len(), 8 + 12);
        assert_eq!(&bytes[..5], &[1, 2, 3, 4, 5]);
        assert_eq!(bytes_as_f32(&bytes[8..]).unwrap(), &depth);
    }
}
