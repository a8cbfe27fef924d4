//! Checkpoints: `<stem>.safetensors` holds every variable of the model (weights and BatchNorm
//! running statistics, under their VarMap names) and the optimiser's momentum buffers (under
//! `optimizer.momentum.<name>`); `<stem>.json` is the sidecar
//! ([`ipc_types::records::checkpoint::CheckpointMeta`], shared with the tools that read it):
//! backbone, rotations, iteration, optimiser hyper-parameters and step count, free-form config
//! and metrics, and the learner's own state. f32 values are stored raw, so a round trip is
//! bit-exact and training resumes exactly.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use candle_core::{Device, Tensor};
use ipc_types::records::checkpoint::{checkpoint_paths, meta_to_json, read_meta, CheckpointMeta};

use crate::model::QModel;
use crate::optim::SgdMomentum;

pub(crate) const MOMENTUM_PREFIX: &str = "optimizer.momentum.";

/// Writes a checkpoint atomically (temporary files renamed into place, sidecar last).
pub fn save(
    stem: &Path,
    model: &QModel,
    opt: &SgdMomentum,
    mut meta: CheckpointMeta,
) -> anyhow::Result<()> {
    let (st, js) = checkpoint_paths(stem);
    if let Some(dir) = st.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut tensors: HashMap<String, Tensor> = model.tensors();
    for (k, v) in &opt.buffers {
        tensors.insert(format!("{MOMENTUM_PREFIX}{k}"), v.clone());
    }
    meta.optimizer_steps = opt.steps;
    meta.learning_rate = opt.learning_rate;
    meta.momentum = opt.momentum;
    meta.weight_decay = opt.weight_decay;
    let tmp_st = st.with_extension("safetensors.tmp");
    candle_core::safetensors::save(&tensors, &tmp_st)
        .with_context(|| format!("writing {}", tmp_st.display()))?;
    std::fs::rename(&tmp_st, &st)?;
    let tmp_js = js.with_extension("json.tmp");
    std::fs::write(&tmp_js, meta_to_json(&meta)?)
        .with_context(|| format!("writing {}", tmp_js.display()))?;
    std::fs::rename(&tmp_js, &js)?;
    Ok(())
}

/// Loads weights, BatchNorm statistics and momentum buffers into `model` and `opt`; checks
/// that the file matches the model (every variable present with its shape).
pub fn load(stem: &Path, model: &QModel, opt: &mut SgdMomentum) -> anyhow::Result<CheckpointMeta> {
    let meta = read_meta(stem)?;
    let model_push = model.num_primitives > 1;
    anyhow::ensure!(
        meta.push == model_push,
        "checkpoint {} is a {} model; the config asks for a {} one: set model.push = {}",
        stem.display(),
        if meta.push {
            "push-and-grasp"
        } else {
            "grasp-only"
        },
        if model_push {
            "push-and-grasp"
        } else {
            "grasp-only"
        },
        meta.push
    );
    anyhow::ensure!(
        meta.backbone == model.backbone
            && meta.num_rotations == model.num_rotations()
            && meta.use_depth == model.use_depth
            && meta.pad_rotations == model.rotations.is_padded(),
        "checkpoint {} is {:?} with {} rotations (depth {}, padded views {}); the model is {:?} with {} (depth {}, padded views {}): set model.pad_rotations to match the sidecar",
        stem.display(),
        meta.backbone,
        meta.num_rotations,
        meta.use_depth,
        meta.pad_rotations,
        model.backbone,
        model.num_rotations(),
        model.use_depth,
        model.rotations.is_padded()
    );
    let (st, _) = checkpoint_paths(stem);
    let tensors = candle_core::safetensors::load(&st, &Device::Cpu)
        .with_context(|| format!("reading {}", st.display()))?;
    for (name, var) in model.named_vars() {
        let t = tensors
            .get(&name)
            .with_context(|| format!("{}: no tensor `{name}`", st.display()))?;
        anyhow::ensure!(
            t.dims() == var.dims(),
            "{}: `{name}` is {:?}, the model has {:?}",
            st.display(),
            t.dims(),
            var.dims()
        );
        var.set(t)?;
    }
    opt.buffers = tensors
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix(MOMENTUM_PREFIX)
                .map(|n| (n.to_string(), v.clone()))
        })
        .collect();
    opt.steps = meta.optimizer_steps;
    Ok(meta)
}

/// A sidecar describing `model` at `iteration` (config, metrics and learner left empty).
pub fn meta_for(model: &QModel, iteration: u64) -> CheckpointMeta {
    CheckpointMeta {
        backbone: model.backbone,
        num_rotations: model.num_rotations(),
        rotation_span_deg: model.rotations.span_deg,
        use_depth: model.use_depth,
        rows: model.rotations.rows,
        cols: model.rotations.cols,
        pad_rotations: model.rotations.is_padded(),
        push: model.num_primitives > 1,
        iteration,
        optimizer_steps: 0,
        learning_rate: 0.0,
        momentum: 0.0,
        weight_decay: 0.0,
        config: serde_json::Value::Null,
        metrics: serde_json::Value::Null,
        learner: serde_json::Value::Null,
    }
}
