//! Ports for fixed-size messages, and the receive side that both inbox kinds share.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use super::{ice, Svc, TransportError};

/// Blocks on `listener` for at most `timeout`: the one wait every inbox uses, with a signal
/// reported as [`TransportError::Interrupted`].
pub(super) fn wait_on(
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

/// The receive side of a topic: what a WaitSet attaches to and how messages come out. Both
/// inbox kinds implement [`Receive::receive`]; everything else is shared.
pub trait Receive {
    /// A received message: a copy (fixed-size messages) or a shared-memory sample (slices).
    type Item;

    /// The next message, if any.
    fn receive(&self) -> Result<Option<Self::Item>, TransportError>;

    /// The event listener that wakes receivers (attach it to a WaitSet).
    fn listener(&self) -> &Listener<Svc>;

    /// The full service name (for errors and logs).
    fn service(&self) -> &str;

    /// Resets the wake-up events (call after the WaitSet reported this inbox).
    fn drain_events(&self) {
        let _ = self.listener().try_wait(|_| {});
    }

    /// Blocks until a message may be waiting or `timeout` passes (a signal ends it with
    /// [`TransportError::Interrupted`]).
    fn wait_for_message(&self, timeout: Duration) -> Result<(), TransportError> {
        wait_on(self.listener(), timeout, self.service())
    }

    /// Resets the wake-ups, then hands every waiting message to `handle`, oldest first.
    fn for_each_waiting(&self, mut handle: impl FnMut(Self::Item)) -> Result<(), TransportError> {
        self.drain_events();
        while let Some(message) = self.receive()? {
            handle(message);
        }
        Ok(())
    }

    /// The newest waiting message, discarding older ones.
    fn receive_latest(&self) -> Result<Option<Self::Item>, TransportError> {
        let mut latest = None;
        while let Some(v) = self.receive()? {
            latest = Some(v);
        }
        Ok(latest)
    }

    /// Blocks until a message arrives or `timeout` passes.
    fn receive_timeout(&self, timeout: Duration) -> Result<Option<Self::Item>, TransportError> {
        if let Some(v) = self.receive()? {
            return Ok(Some(v));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.wait_for_message(left)?;
            if let Some(v) = self.receive()? {
                return Ok(Some(v));
            }
        }
    }
}

/// Sends fixed-size messages and wakes the receivers.
pub struct Outbox<T: Debug + Copy + ZeroCopySend + 'static> {
    pub(super) publisher: Publisher<Svc, T, ()>,
    pub(super) notifier: Notifier<Svc>,
    pub(super) service: String,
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

/// Receives fixed-size messages (copies: they are small); see [`Receive`].
pub struct Inbox<T: Debug + Copy + ZeroCopySend + 'static> {
    pub(super) subscriber: Subscriber<Svc, T, ()>,
    pub(super) listener: Listener<Svc>,
    pub(super) service: String,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Receive for Inbox<T> {
    type Item = T;

    fn receive(&self) -> Result<Option<T>, TransportError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(|e| ice("receive", &self.service, e))?
            .map(|s| *s.payload()))
    }

    fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    fn service(&self) -> &str {
        &self.service
    }
}
