//! Resident memory over repeated inference + training steps, to catch leaks (a retained op
//! graph grows by megabytes per step): `cargo run --release -p inference --example memory_growth`.
use inference::optim::SgdParams;
use inference::QModel;
use ipc_types::config::ModelConfig;

fn rss_mb() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: f64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    pages * 4096.0 / 1e6
}

fn main() -> anyhow::Result<()> {
    let model = QModel::new(&ModelConfig::default(), 224, 224)?;
    let mut opt = model.sgd(SgdParams {
        learning_rate: 1e-4,
        momentum: 0.9,
        weight_decay: 2e-5,
    });
    let hm = inference::HeightmapData {
        rows: 224,
        cols: 224,
        color: vec![90; 224 * 224 * 3],
        depth: vec![0.01; 224 * 224],
    };
    for step in 0..=150 {
        let _ = model.infer(hm.view())?;
        model.train_step(&mut opt, hm.view(), 0, step % 16, 112, 112, 1.0)?;
        model.train_step(&mut opt, hm.view(), 0, (step + 3) % 16, 100, 90, 0.5)?;
        if step % 25 == 0 {
            println!("step {step:4}: rss {:.0} MB", rss_mb());
        }
    }
    Ok(())
}
