//! Request/answer over a pair of topics (robot dashboard, sim-only control): a fresh id per
//! request, answers matched by the id they echo, stale answers of timed-out calls discarded.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;

use super::bus::Bus;
use super::ports::{Inbox, Outbox, Receive};
use super::TransportError;
use crate::services::Topic;
use crate::time::monotonic_ns;

/// Longest single wait of a call, so that the caller's checks (stop, acknowledgements) run.
const CALL_SLICE: Duration = Duration::from_millis(50);

/// A request that carries the id its answer echoes.
pub trait Request: Debug + Copy + ZeroCopySend + 'static {
    fn set_request_id(&mut self, id: u64);
}

/// An answer naming the request it answers.
pub trait Answer: Debug + Copy + ZeroCopySend + 'static {
    fn request_id(&self) -> u64;
}

/// The asking side of a request/answer service.
pub struct Client<Q: Request, A: Answer> {
    requests: Outbox<Q>,
    answers: Inbox<A>,
    last_id: std::cell::Cell<u64>,
}

impl<Q: Request, A: Answer> Client<Q, A> {
    pub fn open(
        bus: &Bus,
        requests: &Topic<Q>,
        answers: &Topic<A>,
    ) -> Result<Self, TransportError> {
        Ok(Self {
            requests: bus.outbox(requests)?,
            answers: bus.inbox(answers)?,
            last_id: std::cell::Cell::new(0),
        })
    }

    /// Sends `request` under a fresh id and waits up to `timeout` for its answer (`None`: no
    /// answer in time, e.g. nobody offers the service). `between` runs before every wait
    /// slice; its error ends the call.
    pub fn call<E: From<TransportError>>(
        &self,
        mut request: Q,
        timeout: Duration,
        mut between: impl FnMut() -> Result<(), E>,
    ) -> Result<Option<A>, E> {
        let id = monotonic_ns().max(self.last_id.get() + 1);
        self.last_id.set(id);
        request.set_request_id(id);
        // Answers to calls that timed out earlier must not be taken for this one.
        while self.answers.receive()?.is_some() {}
        self.requests.send(request)?;
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            between()?;
            let left = deadline.saturating_duration_since(Instant::now());
            if let Some(answer) = self.answers.receive_timeout(left.min(CALL_SLICE))? {
                if answer.request_id() == id {
                    return Ok(Some(answer));
                }
            }
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{RobotRequest, RobotResponse};
    use crate::services;

    #[test]
    fn a_call_takes_only_its_own_answer_and_times_out_without_one() {
        let bus = Bus::open(&format!("utclient{}", std::process::id()), "unit-test").unwrap();
        let client =
            Client::open(&bus, &services::ROBOT_REQUEST, &services::ROBOT_RESPONSE).unwrap();
        let server_in = bus.inbox(&services::ROBOT_REQUEST).unwrap();
        let server_out = bus.outbox(&services::ROBOT_RESPONSE).unwrap();
        // A stale answer from an earlier call is waiting: it must not be taken.
        server_out
            .send(RobotResponse {
                request_id: 1,
                ok: 1,
                ..Default::default()
            })
            .unwrap();
        let answer = client
            .call(RobotRequest::default(), Duration::from_secs(5), || {
                // The server: answers first under another id, then under the request's.
                if let Some(q) = server_in.receive()? {
                    for (id, ok) in [(q.request_id + 7, 0), (q.request_id, 1)] {
                        server_out.send(RobotResponse {
                            request_id: id,
                            ok,
                            ..Default::default()
                        })?;
                    }
                }
                Ok::<(), TransportError>(())
            })
            .unwrap()
            .expect("an answer");
        assert_eq!(answer.ok, 1);
        assert!(answer.request_id > 1);
        let none = client
            .call(RobotRequest::default(), Duration::from_millis(120), || {
                Ok::<(), TransportError>(())
            })
            .unwrap();
        assert!(none.is_none());
    }
}
