//! The inference process's work, testable in-process: heightmap → proposal, transition →
//! acknowledgement and training.

use anyhow::Context;
use ipc_types::config::{Backbone, Config};
use ipc_types::conventions::{pixel_to_world, rotation_to_yaw};
use ipc_types::messages::{
    HeightmapHeader, HeightmapView, ProposalHeader, Transition, TransitionAck,
};

use crate::checkpoint;
use crate::learner::{Learner, Received};
use crate::model::{HeightmapData, HeightmapRef, QMaps, QModel};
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
                num_primitives: 1,
                num_rotations: 0,
                rows: 0,
                cols: 0,
                values: Vec::new(),
            },
            last: None,
        })
    }

    /// Runs the network on one heightmap message, read in place; returns the proposal header
    /// (stamps copied, `qmaps_published_ns` not yet set) and the Q-maps (the payload). The
    /// heightmap is copied only for the learner (it keeps what it trained on).
    pub fn handle_heightmap(
        &mut self,
        header: &HeightmapHeader,
        payload: &[u8],
    ) -> anyhow::Result<(ProposalHeader, &QMaps)> {
        let view = HeightmapView::parse(header, payload)?;
        // A real perception may send NaN or negative heights: those cells read as empty.
        let clean = view.cells.depth.iter().all(|d| d.is_finite() && *d >= 0.0);
        let sanitized: Vec<f32>;
        let depth = if clean {
            view.cells.depth
        } else {
            sanitized = view
                .cells
                .depth
                .iter()
                .map(|d| if d.is_finite() { d.max(0.0) } else { 0.0 })
                .collect();
            &sanitized
        };
        let (rows, cols) = (view.layout.rows, view.layout.cols);
        let hm = HeightmapRef {
            depth,
            ..view.cells
        };
        self.qmaps = self.model.infer(hm)?;
        let best = self
            .qmaps
            .best()
            .context("no valid pixel in any rotation")?;
        let (rotation, row, col, q) = (best.rotation, best.row, best.col, best.q);
        let r = self.model.num_rotations();
        let span = self.model.rotations.span_deg;
        let (x, y) = pixel_to_world(&header.workspace, header.cell_m, row, col);
        let z = depth[row * cols + col] as f64;
        if self.learner.is_some() {
            let owned = HeightmapData {
                rows,
                cols,
                color: view.cells.color.to_vec(),
                depth: depth.to_vec(),
            };
            self.last = Some((header.source_frame_id, owned));
        }
        let proposal = ProposalHeader {
            source_frame_id: header.source_frame_id,
            trigger_id: header.trigger_id,
            stamps: header.stamps,
            primitive: best.primitive as u32,
            num_primitives: self.qmaps.num_primitives as u32,
            rotation_index: rotation as u32,
            num_rotations: r as u32,
            row: row as u32,
            col: col as u32,
            rotation_span_deg: span,
            yaw_rad: rotation_to_yaw(rotation, r, span),
            position_m: [x, y, z],
            q,
            max_q: q,
            rows: rows as u32,
            cols: cols as u32,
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
