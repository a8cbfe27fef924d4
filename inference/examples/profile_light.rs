//! Rough per-stage timing of a backbone's 16-view inference and training step:
//! `cargo run --release -p inference --example profile_light [BACKBONE]` (as `model.backbone` names it)
//! [--unpadded] (the light network when no backbone is named; views padded as the shipped config
//! unless `--unpadded`, as `qpick bench`'s unpadded rows time them).
use std::time::Instant;

use inference::QModel;
use ipc_types::config::{Backbone, ModelConfig};

/// CPU time (user + system) of this process so far, in ms (from /proc/self/stat).
fn cpu_ms() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks * 10.0
}

fn main() -> anyhow::Result<()> {
    ipc_types::heap::keep_freed_memory();
    // A backbone as the config names it (`model.backbone`).
    let backbone: Backbone = match std::env::args().nth(1) {
        None => Backbone::Light,
        Some(name) => serde_json::from_value(serde_json::Value::String(name.clone()))
            .map_err(|e| anyhow::anyhow!("backbone {name:?}: {e}"))?,
    };
    let pad_rotations = std::env::args().nth(2).as_deref() != Some("--unpadded");
    let config = ModelConfig {
        backbone,
        pad_rotations,
        ..ModelConfig::default()
    };
    let model = QModel::new(&config, 224, 224)?;
    let mut best = f64::MAX;
    let hm = inference::HeightmapData {
        rows: 224,
        cols: 224,
        color: vec![90; 224 * 224 * 3],
        depth: vec![0.01; 224 * 224],
    };
    let idx: Vec<usize> = (0..16).collect();
    for _ in 0..10 {
        let t0 = Instant::now();
        let pixels = model.normalised_pixels(hm.view());
        let batch = model.rotated_batch(&pixels, &idx)?;
        let t1 = Instant::now();
        let out = model.forward(&batch, false)?;
        let v = inference::ops::to_vec_f32(&out)?;
        let t2 = Instant::now();
        let q = model.infer(hm.view())?;
        let t3 = Instant::now();
        best = best.min((t3 - t2).as_secs_f64() * 1e3);
        println!(
            "prep+rotate {:.1} ms, forward {:.1} ms, full infer {:.1} ms ({} {})",
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            (t3 - t2).as_secs_f64() * 1e3,
            v.len(),
            q.values.len()
        );
    }
    println!("best full infer {best:.1} ms");
    let (c0, t0) = (cpu_ms(), Instant::now());
    for _ in 0..10 {
        model.infer(hm.view())?;
    }
    println!(
        "infer: {:.1} ms CPU, {:.1} ms wall per call",
        (cpu_ms() - c0) / 10.0,
        t0.elapsed().as_secs_f64() * 100.0
    );
    let mut opt = model.sgd(inference::optim::SgdParams {
        learning_rate: 1e-4,
        momentum: 0.9,
        weight_decay: 2e-5,
    });
    let (c0, t0) = (cpu_ms(), Instant::now());
    for _ in 0..10 {
        model.train_step(&mut opt, hm.view(), 0, 3, 100, 115, 1.0)?;
    }
    println!(
        "train step: {:.1} ms CPU, {:.1} ms wall per call",
        (cpu_ms() - c0) / 10.0,
        t0.elapsed().as_secs_f64() * 100.0
    );
    Ok(())
}
