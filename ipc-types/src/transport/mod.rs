//! How a qpick process speaks the contract over iceoryx2: one node per process ([`Bus`]), every
//! pub-sub topic paired with an event service of the same name so that receivers block in a
//! `WaitSet` instead of polling, and a heartbeat that keeps beating during long computation.

mod bus;
mod client;
mod heartbeat;
mod ports;
mod slice_ports;

pub use bus::Bus;
pub use client::{Answer, Client, Request};
pub use heartbeat::HeartbeatHandle;
pub use ports::{Inbox, Outbox, Receive};
pub use slice_ports::{PayloadWriter, SliceInbox, SliceOutbox, SliceSample};

use std::fmt::Debug;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::services;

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

pub(crate) fn ice(op: &'static str, service: &str, e: impl Debug) -> TransportError {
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
    use std::time::Duration;

    fn unique_prefix(tag: &str) -> String {
        format!("ut{tag}{}", std::process::id())
    }

    /// A bus of its own with both ends of the frame topic.
    fn frame_ports(tag: &str) -> (Bus, SliceInbox<FrameHeader>, SliceOutbox<FrameHeader>) {
        let bus = Bus::open(&unique_prefix(tag), "unit-test").unwrap();
        let inbox = bus.slice_inbox(&services::CAMERA_FRAME).unwrap();
        let outbox = bus.slice_outbox(&services::CAMERA_FRAME, 64).unwrap();
        (bus, inbox, outbox)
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
        let (_bus, inbox, outbox) = frame_ports("b");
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

    #[test]
    fn a_payload_not_written_exactly_to_its_end_is_not_sent() {
        let (_bus, inbox, outbox) = frame_ports("c");
        let short = outbox
            .send_with::<TransportError>(FrameHeader::default(), 8, |_, w| w.put(&[1, 2, 3]))
            .unwrap_err()
            .to_string();
        assert!(short.contains("3 of 8 bytes"), "{short}");
        let over = outbox
            .send_with::<TransportError>(FrameHeader::default(), 4, |_, w| w.put(&[0; 5]))
            .unwrap_err()
            .to_string();
        assert!(
            over.contains("overrun") && over.contains("camera/frame"),
            "{over}"
        );
        let misaligned = outbox
            .send_with::<TransportError>(FrameHeader::default(), 9, |_, w| {
                w.put(&[7])?;
                w.f32s(2).map(|_| ())
            })
            .unwrap_err()
            .to_string();
        assert!(misaligned.contains("aligned"), "{misaligned}");
        assert!(inbox.receive().unwrap().is_none(), "nothing was sent");
        // A well-formed one goes through, header edits included.
        outbox
            .send_with::<TransportError>(FrameHeader::default(), 12, |h, w| {
                h.frame_id = 3;
                w.put(&[9])?;
                w.align(4)?;
                w.f32s(2)?.copy_from_slice(&[0.5, -1.0]);
                Ok(())
            })
            .unwrap();
        let s = inbox.receive().unwrap().unwrap();
        assert_eq!(s.user_header().frame_id, 3);
        assert_eq!(&s.payload()[..4], &[9, 0, 0, 0]);
        assert_eq!(bytes_as_f32(&s.payload()[4..]).unwrap(), &[0.5, -1.0]);
    }
}
