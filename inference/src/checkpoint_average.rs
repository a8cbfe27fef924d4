//! Weight averaging over a training run's kept checkpoints (`qpick ship --average-last K`):
//! the network shipped is the uniform mean of the last K `checkpoints/iter_<n>` files, weights
//! and BatchNorm running statistics alike. Single-sample SGD leaves the last iterate wherever
//! its last few hundred updates pushed it; the mean over the end of the run is the same
//! training's estimate with that noise averaged out (as stochastic weight averaging).
//! The optimiser's momentum buffers are not averaged and not written: the result is a model to
//! deploy, and the learner state in its sidecar is cleared so nobody resumes training from it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use candle_core::{Device, Tensor};
use ipc_types::records::checkpoint::{checkpoint_paths, meta_to_json, read_meta, CheckpointMeta};
use ipc_types::records::session::{iteration_checkpoint, CHECKPOINTS_DIR};

use crate::checkpoint::MOMENTUM_PREFIX;

/// The iterations of the kept checkpoints of a session (`checkpoints/iter_<n>.*` with both
/// files present), ascending.
pub fn kept_iterations(session: &Path) -> Result<Vec<u64>> {
    let dir = session.join(CHECKPOINTS_DIR);
    let entries =
        std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))?;
    let mut out = Vec::new();
    for entry in entries {
        let name = entry?.file_name();
        let Some(n) = name
            .to_str()
            .and_then(|s| s.strip_prefix("iter_"))
            .and_then(|s| s.strip_suffix(".safetensors"))
            .and_then(|s| s.parse::<u64>().ok())
        else {
            continue;
        };
        let (_, sidecar) = checkpoint_paths(&kept_stem(session, n));
        if sidecar.exists() {
            out.push(n);
        }
    }
    out.sort_unstable();
    Ok(out)
}

/// The stem of the checkpoint kept after `iteration` iterations.
fn kept_stem(session: &Path, iteration: u64) -> PathBuf {
    session.join(iteration_checkpoint(iteration))
}

/// The last `count` kept checkpoints of a session, oldest first: their iterations and stems.
pub fn last_kept(session: &Path, count: usize) -> Result<Vec<(u64, PathBuf)>> {
    ensure!(count >= 1, "--average-last {count}: expected 1 or more");
    let kept = kept_iterations(session)?;
    if kept.len() < count {
        bail!(
            "{}: {} kept checkpoints, {count} asked for (learning.checkpoint_every decides how many a run keeps)",
            session.join(CHECKPOINTS_DIR).display(),
            kept.len()
        );
    }
    Ok(kept[kept.len() - count..]
        .iter()
        .map(|&n| (n, kept_stem(session, n)))
        .collect())
}

fn model_tensors(stem: &Path) -> Result<HashMap<String, Tensor>> {
    let (st, _) = checkpoint_paths(stem);
    let mut t = candle_core::safetensors::load(&st, &Device::Cpu)
        .with_context(|| format!("reading {}", st.display()))?;
    t.retain(|name, _| !name.starts_with(MOMENTUM_PREFIX));
    Ok(t)
}

/// Writes the uniform mean of the checkpoints `stems` (same network, every variable present
/// with the same shape) to `out_stem`; returns its sidecar: the newest input's, with the
/// averaged iterations under `metrics.averaged_checkpoint_iterations` and no learner state.
pub fn average_checkpoints(stems: &[PathBuf], out_stem: &Path) -> Result<CheckpointMeta> {
    let Some(first) = stems.first() else {
        bail!("no checkpoints to average");
    };
    let mut meta = read_meta(first)?;
    let mut sum = model_tensors(first)?;
    let mut iterations = vec![meta.iteration];
    for stem in &stems[1..] {
        let m = read_meta(stem)?;
        ensure!(
            m.backbone == meta.backbone
                && m.num_rotations == meta.num_rotations
                && m.use_depth == meta.use_depth
                && m.pad_rotations == meta.pad_rotations
                && m.push == meta.push,
            "{} is {:?} with {} rotations (depth {}, padded {}, push {}); {} is {:?} with {} (depth {}, padded {}, push {}): only checkpoints of one network average",
            stem.display(),
            m.backbone,
            m.num_rotations,
            m.use_depth,
            m.pad_rotations,
            m.push,
            first.display(),
            meta.backbone,
            meta.num_rotations,
            meta.use_depth,
            meta.pad_rotations,
            meta.push
        );
        let tensors = model_tensors(stem)?;
        let (st, _) = checkpoint_paths(stem);
        ensure!(
            tensors.len() == sum.len(),
            "{}: {} variables, {} has {}",
            st.display(),
            tensors.len(),
            first.display(),
            sum.len()
        );
        for (name, acc) in sum.iter_mut() {
            let t = tensors
                .get(name)
                .with_context(|| format!("{}: no tensor `{name}`", st.display()))?;
            ensure!(
                t.dims() == acc.dims(),
                "{}: `{name}` is {:?}, {} has {:?}",
                st.display(),
                t.dims(),
                first.display(),
                acc.dims()
            );
            *acc = (&*acc + t)?;
        }
        iterations.push(m.iteration);
        meta = m;
    }
    let scale = 1.0 / stems.len() as f64;
    let mean: HashMap<String, Tensor> = sum
        .into_iter()
        .map(|(k, v)| Ok((k, v.affine(scale, 0.0)?)))
        .collect::<Result<_>>()?;
    let mut metrics = match std::mem::take(&mut meta.metrics) {
        serde_json::Value::Object(map) => map,
        serde_json::Value::Null => serde_json::Map::new(),
        other => {
            let mut map = serde_json::Map::new();
            map.insert("metrics".into(), other);
            map
        }
    };
    metrics.insert(
        "averaged_checkpoint_iterations".into(),
        serde_json::json!(iterations),
    );
    meta.metrics = serde_json::Value::Object(metrics);
    meta.learner = serde_json::Value::Null;
    let (st, js) = checkpoint_paths(out_stem);
    if let Some(dir) = st.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    candle_core::safetensors::save(&mean, &st)
        .with_context(|| format!("writing {}", st.display()))?;
    std::fs::write(&js, meta_to_json(&meta)?)
        .with_context(|| format!("writing {}", js.display()))?;
    Ok(meta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::{load, meta_for, save};
    use crate::model::QModel;
    use crate::optim::SgdParams;
    use ipc_types::config::ModelConfig;
    use ipc_types::records::session::iteration_checkpoint;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ckpt-avg-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn small_model(seed: u64) -> QModel {
        let config = ModelConfig {
            seed,
            ..ModelConfig::default()
        };
        QModel::new(&config, 32, 32).unwrap()
    }

    #[test]
    fn the_mean_of_kept_checkpoints_is_each_variable_s_mean() {
        let session = scratch("mean");
        let params = SgdParams {
            learning_rate: 1e-3,
            momentum: 0.9,
            weight_decay: 0.0,
        };
        // Three different networks (three seeds) stand in for three points of one run.
        let models: Vec<QModel> = (1..=3).map(small_model).collect();
        // (each takes one step below, so its file has momentum buffers to leave out)
        let hm = crate::HeightmapData {
            rows: 32,
            cols: 32,
            color: vec![90; 32 * 32 * 3],
            depth: vec![0.01; 32 * 32],
        };
        for (i, m) in models.iter().enumerate() {
            let mut opt = m.sgd(params);
            m.train_step(&mut opt, hm.view(), 0, 1, 10, 12, 1.0)
                .unwrap();
            assert!(!opt.buffers.is_empty(), "the saved file has momentum");
            let it = 100 * (i as u64 + 1);
            save(
                &session.join(iteration_checkpoint(it)),
                m,
                &opt,
                meta_for(m, it),
            )
            .unwrap();
        }
        std::fs::write(
            session
                .join(CHECKPOINTS_DIR)
                .join("iter_000400.safetensors"),
            b"",
        )
        .unwrap(); // no sidecar: not a kept checkpoint
        assert_eq!(kept_iterations(&session).unwrap(), vec![100, 200, 300]);
        let kept = last_kept(&session, 2).unwrap();
        assert_eq!(kept.iter().map(|k| k.0).collect::<Vec<_>>(), vec![200, 300]);
        let stems: Vec<PathBuf> = kept.into_iter().map(|k| k.1).collect();
        assert!(last_kept(&session, 4)
            .unwrap_err()
            .to_string()
            .contains("3 kept"));
        let out = session.join("avg");
        let meta = average_checkpoints(&stems, &out).unwrap();
        assert_eq!(meta.iteration, 300);
        assert_eq!(
            meta.metrics["averaged_checkpoint_iterations"],
            serde_json::json!([200, 300])
        );
        assert!(meta.learner.is_null());
        let loaded = small_model(9);
        let mut opt = loaded.sgd(params);
        load(&out, &loaded, &mut opt).unwrap();
        assert!(opt.buffers.is_empty(), "no momentum in an averaged model");
        let (a, b) = (models[1].tensors(), models[2].tensors());
        for (name, var) in loaded.named_vars() {
            let want = ((&a[&name] + &b[&name]).unwrap() * 0.5).unwrap();
            let diff = (var.as_tensor() - want)
                .unwrap()
                .abs()
                .unwrap()
                .flatten_all()
                .unwrap()
                .max(0)
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-6, "{name}: {diff}");
        }
        let _ = std::fs::remove_dir_all(&session);
    }

    #[test]
    fn checkpoints_of_different_networks_are_refused_naming_both() {
        let session = scratch("mixed");
        let a = small_model(1);
        let b = QModel::new(
            &ModelConfig {
                num_rotations: 8,
                ..ModelConfig::default()
            },
            32,
            32,
        )
        .unwrap();
        let params = SgdParams {
            learning_rate: 1e-3,
            momentum: 0.9,
            weight_decay: 0.0,
        };
        let (sa, sb) = (session.join("a"), session.join("b"));
        save(&sa, &a, &a.sgd(params), meta_for(&a, 1)).unwrap();
        save(&sb, &b, &b.sgd(params), meta_for(&b, 2)).unwrap();
        let e = average_checkpoints(&[sa, sb], &session.join("out"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("only checkpoints of one network"), "{e}");
        let _ = std::fs::remove_dir_all(&session);
    }
}
