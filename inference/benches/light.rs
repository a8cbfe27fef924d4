//! `light` backbone: all-rotation inference and one training step at 224 × 224.

use criterion::{criterion_group, criterion_main, Criterion};
use inference::optim::SgdParams;
use inference::{HeightmapData, QModel};
use ipc_types::config::ModelConfig;

fn heightmap() -> HeightmapData {
    let mut hm = HeightmapData::uniform(224, 224, 90, 0.0);
    let cols = hm.cols;
    for r in 80..120 {
        for c in 100..130 {
            hm.depth[r * cols + c] = 0.04;
            hm.color[(r * cols + c) * 3] = 200;
        }
    }
    hm
}

/// All-rotation inference and one SGD training step of `model`, as benchmark group `group`.
fn bench_model(c: &mut Criterion, group: &str, model: &QModel, hm: &HeightmapData) {
    let mut g = c.benchmark_group(group);
    g.sample_size(10);
    g.bench_function("infer_16_rotations_224", |b| {
        b.iter(|| model.infer(hm.view()).unwrap())
    });
    let mut opt = model.sgd(SgdParams {
        learning_rate: 1e-4,
        momentum: 0.9,
        weight_decay: 2e-5,
    });
    g.bench_function("train_step_224", |b| {
        b.iter(|| {
            model
                .train_step(&mut opt, hm.view(), 0, 3, 100, 115, 1.0)
                .unwrap()
        })
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let model = QModel::new(&ModelConfig::default(), 224, 224).unwrap();
    eprintln!("light parameters: {}", model.num_parameters());
    let hm = heightmap();
    bench_model(c, "light", &model, &hm);
    // The paper's backbone through the same pipeline (rotation, our SGD): slow, so opt-in.
    if std::env::var_os("QPICK_BENCH_DENSENET").is_some() {
        let cfg = ModelConfig {
            backbone: ipc_types::config::Backbone::Densenet121,
            ..ModelConfig::default()
        };
        let model = QModel::new(&cfg, 224, 224).unwrap();
        bench_model(c, "densenet121_model", &model, &hm);
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
