//! Rough per-stage timing of the light backbone: `cargo run --release -p inference --example profile_light`.
use std::time::Instant;

use inference::QModel;
use ipc_types::config::ModelConfig;

fn main() -> anyhow::Result<()> {
    let model = QModel::new(&ModelConfig::default(), 224, 224)?;
    let hm = inference::HeightmapData {
        rows: 224,
        cols: 224,
        color: vec![90; 224 * 224 * 3],
        depth: vec![0.01; 224 * 224],
    };
    let idx: Vec<usize> = (0..16).collect();
    for _ in 0..5 {
        let t0 = Instant::now();
        let planes = model.normalised_planes(hm.view());
        let batch = model.rotated_batch(&planes, &idx)?;
        let t1 = Instant::now();
        let out = model.forward(&batch, false)?;
        let v = inference::ops::to_vec_f32(&out)?;
        let t2 = Instant::now();
        let q = model.infer(hm.view())?;
        let t3 = Instant::now();
        println!(
            "prep+rotate {:.1} ms, forward {:.1} ms, full infer {:.1} ms ({} {})",
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            (t3 - t2).as_secs_f64() * 1e3,
            v.len(),
            q.values.len()
        );
    }
    Ok(())
}
