//! The inference process's handler (testable in-process) and its bus loop.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use iceoryx2::prelude::*;
use ipc_types::config::{Backbone, Config};
use ipc_types::conventions::{pixel_to_world, rotation_to_yaw};
use ipc_types::messages::{
    HeightmapHeader, ProcessKind, ProposalHeader, Transition, TransitionAck,
};
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{bytes_as_f32, f32_as_bytes, write_bytes, Bus, TransportError};

use crate::checkpoint;
use crate::learner::{Learner, Received};
use crate::model::{HeightmapData, QMaps, QModel};
use crate::optim::{SgdMomentum, SgdParams};

/// Heightmap → proposal, transition → acknowledgement and training.
pub struct InferenceNode {
    pub model: QModel,
    pub learner: Option<Learner>,
    qmaps: QMaps,
    /// The last heightmap answered, kept for the learner until [`InferenceNode::persist_last`].
    last: Option<(u64, HeightmapData)>,
}

impl InferenceNode {
    /// Builds the model for the config's workspace grid, loads `model.checkpoint` (and, for
    /// densenet121, `model.pretrained_weights`), and opens the learner when learning is on
    /// (which resumes from the session's latest checkpoint if there is one).
    pub fn new(config: &Config) -> anyhow::Result<Self> {
        let ws = &config.workspace.bounds;
        let (rows, cols) = (
            ws.rows(config.workspace.cell_m),
            ws.cols(config.workspace.cell_m),
        );
        let model = QModel::new(&config.model, rows, cols)?;
        if config.model.backbone == Backbone::Densenet121
            && !config.model.pretrained_weights.is_empty()
        {
            let report = crate::densenet::load_pretrained(
                &model.varmap,
                std::path::Path::new(&config.model.pretrained_weights),
            )?;
            tracing::info!(
                loaded = report.loaded.len(),
                missing = report.missing.len(),
                "pretrained weights loaded"
            );
        }
        if !config.model.checkpoint.is_empty() {
            let mut scratch = SgdMomentum::new(Vec::new(), SgdParams::default());
            let meta = checkpoint::load(
                std::path::Path::new(&config.model.checkpoint),
                &model,
                &mut scratch,
            )
            .with_context(|| format!("loading model.checkpoint {}", config.model.checkpoint))?;
            tracing::info!(
                iteration = meta.iteration,
                "loaded checkpoint {}",
                config.model.checkpoint
            );
        }
        let learner = if config.learning.enabled {
            let run_config =
                serde_json::json!({ "model": config.model, "learning": config.learning });
            Some(Learner::open(&config.learning, &model, run_config)?)
        } else {
            None
        };
        tracing::info!(backbone = ?config.model.backbone, parameters = model.num_parameters(), rotations = model.num_rotations(), "model ready");
        Ok(Self {
            model,
            learner,
            qmaps: QMaps {
                num_rotations: 0,
                rows: 0,
                cols: 0,
                values: Vec::new(),
            },
            last: None,
        })
    }

    /// Runs the network on one heightmap message; returns the proposal header (stamps copied,
    /// `qmaps_published_ns` not yet set) and the Q-maps (the payload).
    pub fn handle_heightmap(
        &mut self,
        header: &HeightmapHeader,
        payload: &[u8],
    ) -> anyhow::Result<(ProposalHeader, &QMaps)> {
        let layout = header.validate(payload.len())?;
        let color = payload[..layout.rows * layout.cols * 3].to_vec();
        let depth: Vec<f32> = bytes_as_f32(&payload[layout.depth_offset..layout.total_len])?
            .iter()
            .map(|d| if d.is_finite() { d.max(0.0) } else { 0.0 })
            .collect();
        let hm = HeightmapData {
            rows: layout.rows,
            cols: layout.cols,
            color,
            depth,
        };
        self.qmaps = self.model.infer(hm.view())?;
        let (rotation, row, col, q) = self
            .qmaps
            .best()
            .context("no valid pixel in any rotation")?;
        let r = self.model.num_rotations();
        let span = self.model.rotations.span_deg;
        let (x, y) = pixel_to_world(&header.workspace, header.cell_m, row, col);
        let z = hm.depth[row * hm.cols + col] as f64;
        if self.learner.is_some() {
            self.last = Some((header.source_frame_id, hm));
        }
        let proposal = ProposalHeader {
            source_frame_id: header.source_frame_id,
            trigger_id: header.trigger_id,
            stamps: header.stamps,
            rotation_index: rotation as u32,
            num_rotations: r as u32,
            row: row as u32,
            col: col as u32,
            rotation_span_deg: span,
            yaw_rad: rotation_to_yaw(rotation, r, span),
            position_m: [x, y, z],
            q,
            max_q: q,
            rows: layout.rows as u32,
            cols: layout.cols as u32,
        };
        Ok((proposal, &self.qmaps))
    }

    /// Hands the last answered heightmap to the learner (writes its PNGs into the session);
    /// called after the proposal is out, so persistence is off the proposal's critical path.
    pub fn persist_last(&mut self) -> anyhow::Result<()> {
        if let (Some(learner), Some((frame_id, hm))) = (&mut self.learner, self.last.take()) {
            learner.observe_heightmap(frame_id, hm)?;
        }
        Ok(())
    }

    /// Persists a transition; returns the acknowledgement to send (`None` when learning is off).
    pub fn handle_transition(&mut self, t: &Transition) -> anyhow::Result<Option<TransitionAck>> {
        self.persist_last()?;
        let Some(learner) = &mut self.learner else {
            return Ok(None);
        };
        if learner.receive(t)? == Received::Duplicate {
            tracing::debug!(iteration = t.iteration, "duplicate transition ignored");
        }
        Ok(Some(learner.ack()))
    }

    pub fn has_pending_training(&self) -> bool {
        self.learner.as_ref().is_some_and(|l| l.has_pending())
    }

    /// Trains on one pending transition (+ replay); returns the updated acknowledgement.
    pub fn train_pending(&mut self) -> anyhow::Result<Option<TransitionAck>> {
        let Some(learner) = &mut self.learner else {
            return Ok(None);
        };
        Ok(learner.train_next(&self.model)?.map(|_| learner.ack()))
    }
}

/// Sends a proposal with its Q-maps.
pub fn publish_proposal(
    outbox: &ipc_types::transport::SliceOutbox<ProposalHeader>,
    header: ProposalHeader,
    qmaps: &QMaps,
) -> Result<(), TransportError> {
    let bytes = f32_as_bytes(&qmaps.values);
    outbox.send_with::<TransportError>(header, bytes.len(), |_, out| {
        write_bytes(out, bytes);
        Ok(())
    })
}

/// Serves heightmaps → proposals and transitions → acknowledgements + training on `bus` until
/// SIGINT/SIGTERM or `stop`. Training runs between messages, heightmaps first, so it overlaps
/// the arm's motion: the transition of iteration k arrives after the proposal of k + 1.
pub fn serve(bus: &Bus, config: &Config, stop: &AtomicBool) -> anyhow::Result<()> {
    let heartbeat = bus.start_heartbeat(
        ProcessKind::Inference,
        Duration::from_millis(config.supervisor.heartbeat_period_ms),
    )?;
    let mut node = InferenceNode::new(config)?;
    let r = node.model.num_rotations();
    let (rows, cols) = (node.model.rotations.rows, node.model.rotations.cols);
    let heightmaps = bus.slice_inbox::<HeightmapHeader>(&services::HEIGHTMAP)?;
    let transitions = bus.inbox::<Transition>(&services::TRANSITION)?;
    let proposals = bus.slice_outbox::<ProposalHeader>(&services::PROPOSAL, r * rows * cols * 4)?;
    let acks = bus.outbox::<TransitionAck>(&services::TRANSITION_ACK)?;
    let delay = config.injected_delay(ProcessKind::Inference.name());
    let waitset = bus.waitset()?;
    let hm_guard = waitset.attach_notification(heightmaps.listener())?;
    let tr_guard = waitset.attach_notification(transitions.listener())?;
    let _tick = waitset.attach_interval(Duration::from_millis(50))?;
    heartbeat.set_ready();
    heartbeat.watch_main_loop(
        config.main_loop_stall_limit(),
        config.injected_hang(ProcessKind::Inference.name()),
    );
    tracing::info!("inference ready");

    let mut fatal: Option<anyhow::Error> = None;
    let step = |node: &mut InferenceNode| -> anyhow::Result<()> {
        // Heightmaps first: a proposal is on the arm's critical path, training is not.
        while let Some(sample) = heightmaps.receive()? {
            let h = *sample.user_header();
            match node.handle_heightmap(&h, sample.payload()) {
                Ok((mut proposal, qmaps)) => {
                    drop(sample);
                    if !delay.is_zero() {
                        std::thread::sleep(delay);
                    }
                    proposal.stamps.qmaps_published_ns = monotonic_ns();
                    publish_proposal(&proposals, proposal, qmaps)?;
                    heartbeat.count_handled();
                    node.persist_last()?;
                }
                Err(e) => tracing::warn!(frame_id = h.source_frame_id, "dropped heightmap: {e:#}"),
            }
        }
        while let Some(t) = transitions.receive()? {
            if let Some(ack) = node.handle_transition(&t)? {
                acks.send(ack)?;
            }
        }
        Ok(())
    };
    let result = waitset.wait_and_process(|id| {
        heartbeat.progress();
        if stop.load(Ordering::Relaxed) {
            return CallbackProgression::Stop;
        }
        if id.has_event_from(&hm_guard) {
            heightmaps.drain_events();
        }
        if id.has_event_from(&tr_guard) {
            transitions.drain_events();
        }
        let mut run = || -> anyhow::Result<()> {
            step(&mut node)?;
            while node.has_pending_training() {
                if let Some(ack) = node.train_pending()? {
                    acks.send(ack)?;
                }
                heartbeat.progress();
                step(&mut node)?;
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            Ok(())
        };
        match run() {
            Ok(()) => CallbackProgression::Continue,
            Err(e) => {
                fatal = Some(e);
                CallbackProgression::Stop
            }
        }
    });
    if let Some(e) = fatal {
        return Err(e);
    }
    let result = result.map_err(|e| anyhow::anyhow!("inference waitset failed: {e:?}"))?;
    tracing::info!(?result, "inference stopping");
    Ok(())
}

/// The inference process: opens the bus on the config's prefix and serves until signalled.
pub fn run(config: Config) -> anyhow::Result<()> {
    let bus = Bus::open(&config.deployment.prefix, "inference")?;
    bus.cleanup_dead_nodes();
    serve(&bus, &config, &AtomicBool::new(false))
}
