use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use controller::kinematics::GraspPose;
use controller::primitives::{planner_from_config, Arm};
use controller::servo::fake::FakeRobot;
use controller::trajectory::JointSample;
use ipc_types::Config;

fn bench(c: &mut Criterion) {
    let config = Config::default();
    let mut p = planner_from_config(&config);
    let home = JointSample::at_rest(config.robot.home_joint_positions_rad);
    let q_above = p
        .kin
        .ik_nearest(&GraspPose::new(0.55, 0.1, 0.2, 0.8).isometry(), &home.q)
        .unwrap();
    c.bench_function("ruckig plan 6-DoF rest-to-rest", |b| {
        b.iter(|| p.plan_joint(black_box(&home), black_box(&q_above)))
    });
    let moving = p.joint_move(&home, &q_above).unwrap().samples[40];
    c.bench_function("ruckig plan 6-DoF from motion", |b| {
        b.iter(|| p.plan_joint(black_box(&moving), black_box(&home.q)))
    });
    c.bench_function("ruckig plan 1-D path", |b| {
        b.iter(|| p.plan_path(black_box(2.5), black_box(12.0), black_box(120.0)))
    });
    let above = JointSample::at_rest(q_above);
    let down = GraspPose::new(0.55, 0.1, 0.02, 0.8);
    c.bench_function("cartesian descent 18 cm (plan + IK per tick)", |b| {
        b.iter(|| p.cartesian_move(black_box(&above), black_box(&down)))
    });
    // One grasp-and-place cycle against the in-process robot: simulated duration and wall time.
    let cycle = || {
        let robot = FakeRobot::for_config(&config);
        let mut arm = Arm::new(robot, &config);
        arm.servo.link_mut().object_width_m = Some(0.04);
        arm.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        assert!(arm.place(0).unwrap().placed);
        arm.motion_time_s
    };
    eprintln!(
        "grasp-and-place cycle: {:.2} s of robot time at 125 Hz",
        cycle()
    );
    c.bench_function("grasp-and-place cycle (in-process robot)", |b| {
        b.iter(cycle)
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
