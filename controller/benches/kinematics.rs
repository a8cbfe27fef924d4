use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use controller::kinematics::{GraspPose, Kinematics};
use ipc_types::config::RobotConfig;

fn bench(c: &mut Criterion) {
    let cfg = RobotConfig::default();
    let kin = Kinematics::from_config(&cfg);
    let home = cfg.home_joint_positions_rad;
    let pose = GraspPose::new(0.52, 0.08, 0.03, 0.7).isometry();
    c.bench_function("ik_all (8 solutions)", |b| {
        b.iter(|| kin.ik_all(black_box(&pose)))
    });
    c.bench_function("ik_nearest", |b| {
        b.iter(|| kin.ik_nearest(black_box(&pose), black_box(&home)))
    });
    c.bench_function("fk", |b| b.iter(|| kin.fk(black_box(&home))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
