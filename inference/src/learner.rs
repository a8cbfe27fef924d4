//! The learner: persists transitions and heightmaps into the session, acknowledges what is
//! durable, and trains the Q-network (the new transition, then surprise-biased replay).
//!
//! # Session layout (under `learning.session_dir`; see [`ipc_types::records::session`])
//! * `heightmaps/<frame_id:010>.color.png` (RGB8) and `.depth.png` (16-bit, 10 µm units, as VPG);
//! * `learner/transitions.jsonl`: one [`ReplayEntry`] per line, appended and synced before
//!   the acknowledgement that covers it;
//! * `checkpoints/latest.{safetensors,json}` after every trained iteration and
//!   `checkpoints/iter_<n:06>.*` every `learning.checkpoint_every` iterations. The sidecar's
//!   `learner` field ([`LearnerState`]) holds the replay surprises, the RNG state and
//!   `trained_through`, so a restart continues exactly; transitions persisted but not yet
//!   trained are trained then.
//!
//! # Target
//! `y = r + γ · max Q(s′)` where `max Q(s′)` is the transition's `next_max_q` (the max of the
//! Q-maps proposed for s′) when it arrives. As in VPG, the future value counts only when the
//! action changed the scene (the controller's `SCENE_CHANGED` flag): a grasp that changed
//! nothing has s′ ≈ s, and bootstrapping on it would let a touched-but-failed grasp
//! (0.5 + 0.5·Q(s)) climb toward 1 and be repeated forever.
//!
//! With `learning.refresh_replay_targets`, a replayed transition's target is recomputed with
//! the current network (`max Q(s′)` from a fresh forward pass on s′), so labels do not stay
//! frozen at what an early, untrained network believed.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use ipc_types::config::LearningConfig;
use ipc_types::messages::{Transition, TransitionAck};
use ipc_types::records::checkpoint::checkpoint_paths;
use ipc_types::records::png::{read_color_depth, write_color_depth, ColorDepth};
use ipc_types::records::session::{
    heightmap_paths, iteration_checkpoint, read_replay_log, LearnerState, ReplayEntry,
    DEPTH_PNG_UNIT_M, HEIGHTMAPS_DIR, LATEST_CHECKPOINT, REPLAY_LOG,
};
use ipc_types::time::monotonic_ns;

use crate::checkpoint;
use crate::mirror;
use crate::model::{HeightmapData, QModel, SplitMix64};
use crate::optim::{SgdMomentum, SgdParams};

/// |error| as a replay priority; a Q the network cannot see (NaN, ±∞) gets the lowest
/// priority, not the highest (`total_cmp` sorts NaN above every number).
pub fn finite_surprise(error: f32) -> f32 {
    if error.is_finite() {
        error.abs()
    } else {
        0.0
    }
}

/// Whether a transition's outcome flags say the action changed the scene.
pub fn scene_changed(outcome_flags: u32) -> bool {
    outcome_flags & ipc_types::messages::outcome::SCENE_CHANGED != 0
}

/// The training target of a transition (see the module docs).
pub fn target_value(reward: f32, next_max_q: f32, changed: bool, gamma: f64) -> f32 {
    let future = if changed && next_max_q.is_finite() {
        next_max_q
    } else {
        0.0
    };
    reward + gamma as f32 * future
}

/// Index into a list sorted by ascending surprise drawn with VPG's power law: `u^(1/a)` is
/// distributed with density `a·x^(a−1)` on [0, 1] (numpy's `random.power(a)`), scaled to
/// `[0, n − 1]` and rounded, so the most surprising entries are the most likely.
pub fn power_law_rank(n: usize, u: f64, exponent: f64) -> usize {
    if n <= 1 {
        return 0;
    }
    let x = u.clamp(0.0, 1.0).powf(1.0 / exponent.max(1e-6));
    ((x * (n - 1) as f64).round() as usize).min(n - 1)
}

/// Replay memory in arrival order.
#[derive(Debug, Clone, Default)]
pub struct ReplayMemory {
    pub entries: Vec<ReplayEntry>,
    by_iteration: HashMap<u64, usize>,
}

impl ReplayMemory {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn contains(&self, iteration: u64) -> bool {
        self.by_iteration.contains_key(&iteration)
    }

    pub fn push(&mut self, e: ReplayEntry) {
        self.by_iteration.insert(e.iteration, self.entries.len());
        self.entries.push(e);
    }

    pub fn get_mut(&mut self, iteration: u64) -> Option<&mut ReplayEntry> {
        let i = *self.by_iteration.get(&iteration)?;
        self.entries.get_mut(i)
    }

    /// The entries a replay may draw from: not `exclude`, and — as VPG — of a different reward
    /// than `latest_reward` when there are any (else all the others). Sorted by ascending
    /// surprise (ties by iteration), so rank `n − 1` is the most surprising. Returns
    /// positions in `entries` (never iterations or positions in a sub-slice: VPG's off-by-one).
    pub fn ranked_candidates(
        &self,
        exclude: Option<u64>,
        latest_reward: Option<f32>,
    ) -> Vec<usize> {
        let others: Vec<usize> = (0..self.entries.len())
            .filter(|&i| Some(self.entries[i].iteration) != exclude)
            .collect();
        let mut pool: Vec<usize> = match latest_reward {
            Some(r) => others
                .iter()
                .copied()
                .filter(|&i| self.entries[i].reward != r)
                .collect(),
            None => Vec::new(),
        };
        if pool.is_empty() {
            pool = others;
        }
        pool.sort_by(|&a, &b| {
            let (ea, eb) = (&self.entries[a], &self.entries[b]);
            ea.surprise
                .total_cmp(&eb.surprise)
                .then(ea.iteration.cmp(&eb.iteration))
        });
        pool
    }

    /// Draws one entry (its iteration) for replay; `None` when there is nothing else.
    pub fn sample(
        &self,
        rng: &mut SplitMix64,
        exponent: f64,
        exclude: Option<u64>,
        latest_reward: Option<f32>,
    ) -> Option<u64> {
        let ranked = self.ranked_candidates(exclude, latest_reward);
        if ranked.is_empty() {
            return None;
        }
        let rank = power_law_rank(ranked.len(), rng.next_f64(), exponent);
        Some(self.entries[ranked[rank]].iteration)
    }
}

/// Rounds depths to what the 16-bit PNG stores, so live and reloaded heightmaps agree.
pub fn quantise_depth(hm: &mut HeightmapData) {
    for d in &mut hm.depth {
        let v = if d.is_finite() { *d } else { 0.0 };
        *d = depth_level(v) as f32 * DEPTH_PNG_UNIT_M;
    }
}

/// The 16-bit PNG level of a depth (m); NaN stores as 0.
fn depth_level(d: f32) -> u16 {
    (d / DEPTH_PNG_UNIT_M).round().clamp(0.0, u16::MAX as f32) as u16
}

/// Writes colour and depth PNGs of a (quantised) heightmap.
pub fn save_heightmap_png(dir: &Path, frame_id: u64, hm: &HeightmapData) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (cp, dp) = heightmap_paths(dir, frame_id);
    let pair = ColorDepth {
        width: hm.cols as u32,
        height: hm.rows as u32,
        color: hm.color.clone(),
        depth: hm.depth.iter().map(|&d| depth_level(d)).collect(),
    };
    Ok(write_color_depth(&cp, &dp, &pair)?)
}

/// Reads a heightmap written by [`save_heightmap_png`].
pub fn load_heightmap_png(dir: &Path, frame_id: u64) -> anyhow::Result<HeightmapData> {
    let (cp, dp) = heightmap_paths(dir, frame_id);
    let pair = read_color_depth(&cp, &dp)?;
    Ok(HeightmapData {
        rows: pair.height as usize,
        cols: pair.width as usize,
        color: pair.color,
        depth: pair
            .depth
            .into_iter()
            .map(|l| l as f32 * DEPTH_PNG_UNIT_M)
            .collect(),
    })
}

/// Recent heightmaps kept in memory (by frame id).
const CACHE_LEN: usize = 64;

/// What the learner did with one transition message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received {
    /// Persisted and queued for training.
    Persisted,
    /// Already known (a resend after a restart): ignored.
    Duplicate,
}

pub struct Learner {
    config: LearningConfig,
    pub optimizer: SgdMomentum,
    pub memory: ReplayMemory,
    rng: SplitMix64,
    session: Option<PathBuf>,
    log: Option<std::fs::File>,
    cache: HashMap<u64, HeightmapData>,
    cache_order: VecDeque<u64>,
    /// Persisted iterations at or above `watermark`.
    above: BTreeSet<u64>,
    /// Every iteration below this is persisted.
    watermark: u64,
    /// Persisted, not yet trained, in arrival order.
    pending: VecDeque<u64>,
    pub state: LearnerState,
    /// Free-form config stored in checkpoint sidecars.
    pub run_config: serde_json::Value,
}

impl Learner {
    /// Opens the learner; with a session directory, resumes from its latest checkpoint and
    /// transitions log (loading the weights into `model`).
    pub fn open(
        config: &LearningConfig,
        model: &QModel,
        run_config: serde_json::Value,
    ) -> anyhow::Result<Learner> {
        let mut learner = Learner {
            config: config.clone(),
            optimizer: model.sgd(SgdParams {
                learning_rate: config.learning_rate,
                momentum: config.momentum,
                weight_decay: config.weight_decay,
            }),
            memory: ReplayMemory::default(),
            rng: SplitMix64(0x005E_ED0F_1EA2),
            session: (!config.session_dir.is_empty()).then(|| PathBuf::from(&config.session_dir)),
            log: None,
            cache: HashMap::new(),
            cache_order: VecDeque::new(),
            above: BTreeSet::new(),
            watermark: 0,
            pending: VecDeque::new(),
            state: LearnerState::default(),
            run_config,
        };
        learner.state.rng = learner.rng.0;
        if let Some(dir) = learner.session.clone() {
            let log_path = dir.join(REPLAY_LOG);
            if let Some(parent) = log_path.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            let latest = dir.join(LATEST_CHECKPOINT);
            if checkpoint_paths(&latest).1.exists() {
                let meta = checkpoint::load(&latest, model, &mut learner.optimizer)?;
                learner.state = serde_json::from_value(meta.learner)
                    .context("learner state in the latest checkpoint")?;
                learner.rng = SplitMix64(learner.state.rng);
                tracing::info!(
                    iteration = meta.iteration,
                    "learner resumed from {}",
                    latest.display()
                );
            }
            // A torn last line after a crash is skipped: that transition was never acknowledged.
            for e in read_replay_log(&log_path)? {
                if !learner.memory.contains(e.iteration) {
                    learner.remember(e);
                }
            }
            // Pending after a restart: what the checkpoint had not trained yet, and whatever
            // was persisted after it was written.
            let surprise: HashMap<u64, f32> = learner.state.surprise.iter().copied().collect();
            let untrained: BTreeSet<u64> = learner.state.untrained.iter().copied().collect();
            for e in &mut learner.memory.entries {
                match surprise.get(&e.iteration) {
                    Some(s) => {
                        e.surprise = *s;
                        if untrained.contains(&e.iteration) {
                            learner.pending.push_back(e.iteration);
                        }
                    }
                    None => learner.pending.push_back(e.iteration),
                }
            }
            learner.log = Some(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&log_path)?,
            );
        }
        Ok(learner)
    }

    fn remember(&mut self, e: ReplayEntry) {
        let it = e.iteration;
        self.memory.push(e);
        if it >= self.watermark {
            self.above.insert(it);
        }
        while self.above.remove(&self.watermark) {
            self.watermark += 1;
        }
    }

    /// Keeps a heightmap (quantised as its PNG) for the transitions that will refer to it,
    /// writing it into the session.
    pub fn observe_heightmap(
        &mut self,
        frame_id: u64,
        mut hm: HeightmapData,
    ) -> anyhow::Result<()> {
        quantise_depth(&mut hm);
        if let Some(dir) = &self.session {
            save_heightmap_png(&dir.join(HEIGHTMAPS_DIR), frame_id, &hm)?;
        }
        if self.cache.insert(frame_id, hm).is_none() {
            self.cache_order.push_back(frame_id);
        }
        while self.cache_order.len() > CACHE_LEN {
            if let Some(old) = self.cache_order.pop_front() {
                self.cache.remove(&old);
            }
        }
        Ok(())
    }

    fn heightmap(&self, frame_id: u64) -> Option<HeightmapData> {
        if let Some(h) = self.cache.get(&frame_id) {
            return Some(h.clone());
        }
        let dir = self.session.as_ref()?.join(HEIGHTMAPS_DIR);
        load_heightmap_png(&dir, frame_id).ok()
    }

    /// Persists a transition (append + sync) unless it is a duplicate by iteration.
    pub fn receive(&mut self, t: &Transition) -> anyhow::Result<Received> {
        if self.memory.contains(t.iteration) {
            return Ok(Received::Duplicate);
        }
        let label = target_value(
            t.reward,
            t.next_max_q,
            scene_changed(t.outcome),
            self.config.gamma,
        );
        let e = ReplayEntry {
            iteration: t.iteration,
            frame_id_s: t.frame_id_s,
            frame_id_s_next: t.frame_id_s_next,
            rotation: t.action.rotation_index,
            row: t.action.row,
            col: t.action.col,
            reward: t.reward,
            next_max_q: t.next_max_q,
            predicted_q: t.predicted_q,
            label,
            outcome: t.outcome,
            epsilon: t.epsilon,
            surprise: finite_surprise(t.predicted_q - label),
            primitive: t.action.primitive,
        };
        if let Some(log) = &mut self.log {
            log.write_all(ipc_types::records::to_json_line(&e)?.as_bytes())?;
            log.sync_data()?;
        }
        self.remember(e);
        self.pending.push_back(t.iteration);
        Ok(Received::Persisted)
    }

    /// The acknowledgement of what is persisted and trained.
    pub fn ack(&self) -> TransitionAck {
        TransitionAck {
            persisted_through: self.watermark,
            trained_updates: self.state.trained_updates,
            last_loss: self.state.last_loss,
            stamp_ns: monotonic_ns(),
            ..Default::default()
        }
    }

    pub fn has_pending(&self) -> bool {
        !self.pending.is_empty()
    }

    fn update(
        &mut self,
        model: &QModel,
        iteration: u64,
        fresh: bool,
    ) -> anyhow::Result<Option<f32>> {
        let Some(mut e) = self.memory.get_mut(iteration).cloned() else {
            return Ok(None);
        };
        if !fresh && self.config.refresh_replay_targets {
            if let Some(label) = self.refreshed_label(model, &e)? {
                e.label = label;
                if let Some(m) = self.memory.get_mut(iteration) {
                    m.label = label;
                }
            }
        }
        let Some(hm) = self.heightmap(e.frame_id_s) else {
            // Without a session only recent heightmaps are kept: replays of older ones skip.
            if fresh {
                tracing::warn!(
                    iteration,
                    frame = e.frame_id_s,
                    "no heightmap for the transition; not trained"
                );
            } else {
                tracing::debug!(
                    iteration,
                    frame = e.frame_id_s,
                    "no heightmap for the replayed transition"
                );
            }
            return Ok(None);
        };
        // A grasp is trained on the mirrored scene half the time (the coin drawn from the
        // learner's own generator, so a resumed run draws the same ones).
        let mirrored =
            self.config.mirror_augmentation && e.primitive == 0 && self.rng.next_u64() & 1 == 1;
        let (hm, rotation, row) = match mirrored {
            // An action out of range stays as it is: the model refuses it below.
            true if (e.row as usize) < hm.rows && (e.rotation as usize) < model.num_rotations() => {
                (
                    mirror::mirrored_heightmap(&hm),
                    mirror::mirrored_rotation(e.rotation as usize, model.num_rotations()),
                    mirror::mirrored_row(e.row as usize, hm.rows),
                )
            }
            _ => (hm, e.rotation as usize, e.row as usize),
        };
        // An action the network cannot score (out of range, or a pixel outside the view of its
        // rotation) is remembered but not trained on: a bad message must not stop the learner.
        let step = match model.train_step(
            &mut self.optimizer,
            hm.view(),
            e.primitive as usize,
            rotation,
            row,
            e.col as usize,
            e.label,
        ) {
            Ok(step) => step,
            Err(err) => {
                tracing::warn!(iteration, "transition not trained: {err:#}");
                // Never the replay's favourite again: it cannot be trained.
                if let Some(m) = self.memory.get_mut(iteration) {
                    m.surprise = 0.0;
                }
                return Ok(None);
            }
        };
        if let Some(m) = self.memory.get_mut(iteration) {
            m.surprise = finite_surprise(step.predicted - e.label);
        }
        self.state.trained_updates += 1;
        self.state.last_loss = step.loss;
        Ok(Some(step.loss))
    }

    /// The target of a replayed transition with max Q(s′) from the current network; `None`
    /// when nothing bootstraps (the scene did not change) or s′ is not available.
    fn refreshed_label(&self, model: &QModel, e: &ReplayEntry) -> anyhow::Result<Option<f32>> {
        if !scene_changed(e.outcome) {
            return Ok(None);
        }
        let Some(next) = self.heightmap(e.frame_id_s_next) else {
            return Ok(None);
        };
        let q = model.infer(next.view())?;
        let max_q = q.best().map_or(f32::NEG_INFINITY, |b| b.q);
        Ok(Some(target_value(e.reward, max_q, true, self.config.gamma)))
    }

    /// Trains on the oldest pending transition, then `replay_updates_per_iteration` replayed
    /// ones, and writes the checkpoints. Returns the iteration trained, if any.
    pub fn train_next(&mut self, model: &QModel) -> anyhow::Result<Option<u64>> {
        let Some(iteration) = self.pending.pop_front() else {
            return Ok(None);
        };
        self.update(model, iteration, true)?;
        let latest_reward = self.memory.get_mut(iteration).map(|e| e.reward);
        for _ in 0..self.config.replay_updates_per_iteration {
            if let Some(it) = self.memory.sample(
                &mut self.rng,
                self.config.replay_bias_exponent,
                Some(iteration),
                latest_reward,
            ) {
                self.update(model, it, false)?;
            }
        }
        self.state.trained_through = self.state.trained_through.max(iteration + 1);
        self.state.rng = self.rng.0;
        self.save_checkpoints(model, iteration)?;
        Ok(Some(iteration))
    }

    fn save_checkpoints(&mut self, model: &QModel, iteration: u64) -> anyhow::Result<()> {
        let Some(dir) = &self.session else {
            return Ok(());
        };
        self.state.surprise = self
            .memory
            .entries
            .iter()
            .map(|e| (e.iteration, e.surprise))
            .collect();
        self.state.untrained = self.pending.iter().copied().collect();
        let mut meta = checkpoint::meta_for(model, iteration + 1);
        meta.config = self.run_config.clone();
        meta.learner = serde_json::to_value(&self.state)?;
        meta.metrics = serde_json::json!({
            "trained_updates": self.state.trained_updates,
            "last_loss": self.state.last_loss,
            "replay_size": self.memory.len(),
        });
        checkpoint::save(
            &dir.join(LATEST_CHECKPOINT),
            model,
            &self.optimizer,
            meta.clone(),
        )?;
        if (iteration + 1).is_multiple_of(self.config.checkpoint_every.max(1) as u64) {
            checkpoint::save(
                &dir.join(iteration_checkpoint(iteration + 1)),
                model,
                &self.optimizer,
                meta,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::config::ModelConfig;
    use ipc_types::messages::{outcome, Action};

    /// The session files the learner writes ([`ipc_types::records::session`]) read back on a
    /// restart: the replay log whole (a torn last line skipped) and the heightmap PNGs.
    #[test]
    fn session_files_written_by_the_learner_read_back_after_a_restart() {
        let model = QModel::new(&ModelConfig::default(), 40, 40).unwrap();
        let dir = std::env::temp_dir().join(format!("learner-session-{}", std::process::id()));
        // A session left by an earlier run would be resumed.
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = LearningConfig {
            session_dir: dir.display().to_string(),
            ..Default::default()
        };
        let mut l = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
        let hm = HeightmapData {
            rows: 40,
            cols: 40,
            color: (0..4800).map(|v| (v % 251) as u8).collect(),
            depth: (0..1600).map(|k| k as f32 * 0.0000321).collect(),
        };
        l.observe_heightmap(7, hm.clone()).unwrap();
        for iteration in [0, 1] {
            let t = Transition {
                iteration,
                frame_id_s: 7,
                frame_id_s_next: 8,
                action: Action {
                    rotation_index: 0,
                    row: 2,
                    col: 3,
                    primitive: 0,
                },
                reward: 0.5,
                predicted_q: f32::NAN,
                next_max_q: 0.25,
                outcome: outcome::CONTACT | outcome::SCENE_CHANGED,
                ..Default::default()
            };
            assert_eq!(l.receive(&t).unwrap(), Received::Persisted);
        }
        drop(l);
        let log = dir.join(REPLAY_LOG);
        std::fs::OpenOptions::new()
            .append(true)
            .open(&log)
            .unwrap()
            .write_all(b"{\"iteration\":2,\"fr")
            .unwrap();
        let r = Learner::open(&cfg, &model, serde_json::Value::Null).unwrap();
        assert_eq!(r.memory.len(), 2);
        assert_eq!(r.ack().persisted_through, 2);
        assert!(r.has_pending(), "persisted, never trained");
        let e = &r.memory.entries[1];
        assert_eq!((e.iteration, e.col), (1, 3));
        assert!(e.predicted_q.is_nan());
        assert_eq!(e.label, 0.5 + 0.5 * 0.25);
        let back = load_heightmap_png(&dir.join(HEIGHTMAPS_DIR), 7).unwrap();
        let mut quantised = hm;
        quantise_depth(&mut quantised);
        assert_eq!(back, quantised);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
