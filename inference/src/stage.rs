//! The inference stage's handlers: heightmaps → proposals first (they are on the arm's
//! critical path), then transitions → acknowledgements, and training between messages, so
//! that it overlaps the arm's motion (the transition of iteration k arrives after the proposal
//! of k + 1).
//!
//! Training is deterministic: before a heightmap is answered, every transition already
//! published is received and trained on. The controller publishes iteration k's transition
//! before it moves for k + 1 and triggers the frame of k + 2, so the proposal of k + 2 always
//! sees the network trained through k, and each replay draw sees the memory through the
//! transition it trains — whatever the machine's load. (Training only between messages let a
//! frame that came quickly, after an action that did not move, be answered with older weights,
//! and two runs with the same seeds parted on the same heightmap after 128 identical actions:
//! README, "The 300-cell empty test in training".)

use std::sync::atomic::AtomicBool;

use ipc_types::config::Config;
use ipc_types::messages::ProcessKind;
use ipc_types::services;
use ipc_types::stage::{open_process_bus, Inputs, StageRunner};
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{Bus, Receive, TransportError};

use crate::node::InferenceNode;

/// Serves on `bus` until SIGINT/SIGTERM or `stop`.
pub fn serve(bus: &Bus, config: &Config, stop: &AtomicBool) -> anyhow::Result<()> {
    // Beating (STARTING) before the model loads: that can take a while.
    let runner = StageRunner::start(bus, config, ProcessKind::Inference)?;
    let mut node = InferenceNode::new(config)?;
    let r = node.model.num_rotations();
    let (rows, cols) = (node.model.rotations.rows, node.model.rotations.cols);
    let heightmaps = bus.slice_inbox(&services::HEIGHTMAP)?;
    let transitions = bus.inbox(&services::TRANSITION)?;
    let channels = node.model.num_primitives;
    let proposals = bus.slice_outbox(&services::PROPOSAL, channels * r * rows * cols * 4)?;
    let acks = bus.outbox(&services::TRANSITION_ACK)?;
    // Persists (and acknowledges) every transition published so far.
    let receive_transitions = |node: &mut InferenceNode| -> anyhow::Result<()> {
        while let Some(t) = transitions.receive()? {
            if let Some(ack) = node.handle_transition(&t)? {
                acks.send(ack)?;
            }
        }
        Ok(())
    };
    let inputs = Inputs::new()
        .on(&heightmaps, |node: &mut InferenceNode, cx| {
            while let Some(sample) = heightmaps.receive()? {
                receive_transitions(node)?;
                while node.has_pending_training() {
                    if let Some(ack) = node.train_pending()? {
                        acks.send(ack)?;
                    }
                }
                let h = *sample.user_header();
                match node.handle_heightmap(&h, sample.payload()) {
                    Ok((mut proposal, qmaps)) => {
                        drop(sample);
                        cx.apply_injected_delay();
                        proposal.stamps.qmaps_published_ns = monotonic_ns();
                        let len = qmaps.values.len() * 4;
                        proposals.send_with::<TransportError>(proposal, len, |_, out| {
                            out.put_f32s(&qmaps.values)
                        })?;
                        cx.count_handled();
                        node.persist_last()?;
                    }
                    Err(e) => {
                        tracing::warn!(frame_id = h.source_frame_id, "dropped heightmap: {e:#}")
                    }
                }
            }
            Ok(())
        })
        .on(&transitions, |node, _| receive_transitions(node))
        .between_messages(|node, _| {
            if !node.has_pending_training() {
                return Ok(false);
            }
            if let Some(ack) = node.train_pending()? {
                acks.send(ack)?;
            }
            Ok(true)
        });
    runner.serve(&mut node, inputs, stop)
}

/// The inference process: opens the bus on the config's prefix and serves until signalled.
pub fn run(config: Config) -> anyhow::Result<()> {
    let bus = open_process_bus(&config, ProcessKind::Inference)?;
    serve(&bus, &config, &AtomicBool::new(false))
}
