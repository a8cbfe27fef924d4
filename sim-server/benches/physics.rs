//! Physics benches: a servo tick with 30 blocks, lockstep servo ticks over iceoryx2 at 125 and
//! 500 Hz (× real time = servo period / time per tick), and a 30-object reset.
//!
//! `cargo bench -p sim-server --bench physics`

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Outbox};
use ipc_types::{Config, RobotState, ServoCommand};
use sim_server::world::SimWorld;
use support::{next, state_of_tick, ServerThread};

fn physics_step(c: &mut Criterion) {
    let config = Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    w.reset_random(1, 30);
    let q = w.joint_positions();
    let mut g = c.benchmark_group("physics");
    g.bench_function("servo_tick_30_objects_settled_125hz", |b| {
        b.iter(|| w.step_tick(q))
    });
    g.bench_function("servo_tick_30_objects_awake_125hz", |b| {
        b.iter(|| {
            w.phys.wake_up_all(true);
            w.step_tick(q)
        })
    });
    g.sample_size(10);
    g.bench_function("reset_30_objects", |b| {
        let mut seed = 0;
        b.iter(|| {
            seed += 1;
            w.reset_random(seed, 30)
        })
    });
    g.finish();
}

fn lockstep(c: &mut Criterion) {
    let mut g = c.benchmark_group("lockstep_ipc_30_objects");
    for rate in [125.0, 500.0] {
        let prefix = format!("bench{}r{}", std::process::id(), rate as u32);
        let mut config = Config::default();
        config.deployment.prefix = prefix.clone();
        config.clock.servo_rate_hz = rate;
        config.sim.default_object_count = 30;
        let server = ServerThread::start(&config, "sim-bench");
        let bus = Bus::open(&prefix, "bench-client").unwrap();
        let states: Inbox<RobotState> = bus.inbox(&services::ROBOT_STATE).unwrap();
        let commands: Outbox<ServoCommand> = bus.outbox(&services::SERVO_COMMAND).unwrap();
        let mut s = next(&states, 30);
        let mut tick = |n: u64| {
            let t = Instant::now();
            for _ in 0..n {
                commands
                    .send(ServoCommand {
                        tick: s.tick + 1,
                        joint_positions_rad: s.joint_positions_rad,
                        gripper_target_width_m: 0.085,
                        gripper_force_n: 20.0,
                        ..Default::default()
                    })
                    .unwrap();
                s = state_of_tick(&states, s.tick + 1);
            }
            t.elapsed()
        };
        g.bench_function(format!("servo_tick_{}hz", rate as u32), |b| {
            b.iter_custom(&mut tick)
        });
        // × real time over 2000 ticks, printed for BENCHMARKS.md.
        let n = 2000;
        let took = tick(n);
        let per_tick = took.as_secs_f64() / n as f64;
        println!(
            "lockstep {rate} Hz, 30 objects: {:.1} µs per tick = {:.1}× real time",
            per_tick * 1e6,
            (1.0 / rate) / per_tick
        );
        server.stop();
    }
    g.finish();
}

criterion_group!(benches, physics_step, lockstep);
criterion_main!(benches);
