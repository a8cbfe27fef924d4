//! The controller's side of the learner edge: transitions out, kept until the learner
//! acknowledges them as durable, and resent when an acknowledgement is overdue (a learner
//! that restarted gets what it missed).

use std::time::{Duration, Instant};

use ipc_types::messages::{Transition, TransitionAck};
use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Outbox, Receive, TransportError};

use crate::episode::TransitionRecord;

/// Most unacknowledged transitions kept; older ones are forgotten with a warning.
const UNACKED_CAP: usize = 4096;

pub struct LearnerLink {
    transitions: Outbox<Transition>,
    acks: Inbox<TransitionAck>,
    ack_timeout: Duration,
    /// Published but not yet acknowledged, with when each was last sent (`None`: never, as
    /// the tail of a transition log read at start).
    pub unacked: Vec<(TransitionRecord, Option<Instant>)>,
}

impl LearnerLink {
    pub fn open(bus: &Bus, ack_timeout: Duration) -> Result<Self, TransportError> {
        Ok(Self {
            transitions: bus.outbox(&services::TRANSITION)?,
            acks: bus.inbox(&services::TRANSITION_ACK)?,
            ack_timeout,
            unacked: Vec::new(),
        })
    }

    /// Sends a transition and keeps it until acknowledged.
    pub fn publish(&mut self, rec: &TransitionRecord) -> Result<(), TransportError> {
        self.transitions.send(rec.to_message())?;
        self.unacked.push((rec.clone(), Some(Instant::now())));
        self.service_acks()
    }

    /// Drops acknowledged transitions; resends the rest when the ack is overdue.
    pub fn service_acks(&mut self) -> Result<(), TransportError> {
        while let Some(ack) = self.acks.receive()? {
            self.unacked
                .retain(|(r, _)| r.iteration >= ack.persisted_through);
        }
        let timeout = self.ack_timeout;
        let overdue = self
            .unacked
            .iter()
            .any(|(_, sent)| sent.is_none_or(|t| t.elapsed() >= timeout));
        if overdue {
            for (rec, sent) in &mut self.unacked {
                self.transitions.send(rec.to_message())?;
                *sent = Some(Instant::now());
            }
        }
        if self.unacked.len() > UNACKED_CAP {
            let drop = self.unacked.len() - UNACKED_CAP;
            tracing::warn!("no learner acknowledges: forgetting {drop} old transitions");
            self.unacked.drain(..drop);
        }
        Ok(())
    }
}
