//! `densenet121` backbone timings: a 16-rotation forward at 224² (inference, BatchNorm in eval
//! mode) and one training step at 224² (forward in train mode, loss at one pixel, backward, SGD
//! update). Run: `cargo bench -p inference --bench densenet`.

use std::time::Duration;

use candle_core::{DType, Device, Tensor};
use candle_nn::{Optimizer, VarBuilder, VarMap, SGD};
use criterion::{criterion_group, criterion_main, Criterion};
use inference::densenet::DenseNet121QNet;
use inference::QNetwork;

const SIDE: usize = 224;
const ROTATIONS: usize = 16;

fn build() -> (VarMap, DenseNet121QNet) {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let net = DenseNet121QNet::new(vb, true).expect("build densenet121");
    (varmap, net)
}

fn forward_16_rotations(c: &mut Criterion) {
    let (_varmap, net) = build();
    let x = Tensor::randn(0f32, 1.0, (ROTATIONS, 4, SIDE, SIDE), &Device::Cpu).unwrap();
    c.bench_function("densenet121/forward_16rot_224", |b| {
        b.iter(|| {
            let q = net.forward(&x, false).unwrap();
            assert_eq!(q.dims(), &[ROTATIONS, 1, SIDE, SIDE]);
            q
        })
    });
}

fn training_step(c: &mut Criterion) {
    let (varmap, net) = build();
    let mut sgd = SGD::new(varmap.all_vars(), 1e-4).unwrap();
    let x = Tensor::randn(0f32, 1.0, (1, 4, SIDE, SIDE), &Device::Cpu).unwrap();
    c.bench_function("densenet121/train_step_224", |b| {
        b.iter(|| {
            let q = net.forward(&x, true).unwrap();
            let at = q.narrow(2, 100, 1).unwrap().narrow(3, 120, 1).unwrap();
            let loss = (at - 1.0).unwrap().sqr().unwrap().sum_all().unwrap();
            sgd.backward_step(&loss).unwrap();
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    targets = forward_16_rotations, training_step
}
criterion_main!(benches);
