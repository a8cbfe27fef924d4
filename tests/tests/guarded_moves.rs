//! Guarded moves against the simulated arm (in process, no IPC): a grasp whose open fingers
//! land on top of a block stops on the robot's TCP force reading, under the robot's force
//! limit, and carries on; the same grasp unguarded presses the block until the protective
//! stop ends it.

use std::time::Duration;

use controller::primitives::{Arm, GraspOutcome};
use controller::servo::{RobotLink, ServoError};
use ipc_types::messages::{RobotState, ServoCommand};
use ipc_types::Config;
use sim_server::objects::{ShapeKind, COLORS};
use sim_server::scene::SceneObject;
use sim_server::servo::Robot;
use sim_server::world::SimWorld;

/// The simulated robot driven tick by tick by the controller's servo loop.
struct InProcess {
    robot: Robot,
    outbox: Option<RobotState>,
    peak_force_n: f64,
}

impl InProcess {
    fn observe(&mut self, s: RobotState) -> RobotState {
        self.peak_force_n = self.peak_force_n.max(s.tcp_force_magnitude_n());
        s
    }
}

impl RobotLink for InProcess {
    fn next_state(
        &mut self,
        after: Option<u64>,
        _timeout: Duration,
    ) -> Result<Option<RobotState>, ServoError> {
        if let Some(s) = self.outbox.take() {
            return Ok(Some(s));
        }
        let s = match after {
            None => self.robot.state(),
            // Nothing sent: the robot ticks on holding its set-point.
            Some(_) => self.robot.servo(None, false),
        };
        Ok(Some(self.observe(s)))
    }

    fn poll_latest(&mut self) -> Result<Option<RobotState>, ServoError> {
        Ok(Some(
            self.outbox.take().unwrap_or_else(|| self.robot.state()),
        ))
    }

    fn send(&mut self, command: &ServoCommand) -> Result<(), ServoError> {
        let s = self.robot.servo(Some(command), false);
        self.outbox = Some(self.observe(s));
        Ok(())
    }
}

/// A plank (15 × 7.5 × 3.75 cm, long along x) flat at (0.5, 0), settled; the arm at home.
fn arm_over_a_plank(config: &Config) -> Arm<InProcess> {
    let mut world = SimWorld::new(config).expect("default cell");
    world.add_object(&SceneObject {
        shape: ShapeKind::Plank,
        position_m: [0.5, 0.0, 0.01875],
        orientation_rpy: [0.0; 3],
        color: COLORS[0],
        scale: 1.5,
    });
    world.run_for(0.5);
    let link = InProcess {
        robot: Robot::new(world),
        outbox: None,
        peak_force_n: 0.0,
    };
    Arm::new(link, config)
}

const PLANK_TOP_M: f64 = 0.0375;

/// A grasp at the plank's centre with the fingers opening along its length (so they come
/// down on its top), aimed 3 cm into it, as a policy that misjudged it would.
fn grasp_onto_the_plank(arm: &mut Arm<InProcess>, fingers_floor_z: Option<f64>) -> GraspOutcome {
    let z = arm.grasp_height(PLANK_TOP_M);
    arm.grasp_at(0.5, 0.0, z, 0.0, fingers_floor_z)
        .expect("the simulated link does not fail")
}

#[test]
fn a_guarded_grasp_onto_a_block_stops_under_the_force_limit_and_carries_on() {
    let mut config = Config::default();
    config.robot.stop_on_object_force = true;
    config.controller.guard_force_n = 30.0;
    let limit_n = config.robot.collision_force_limit_n;

    // The heightmap saw the plank under the fingers: the descent slows above it.
    let mut arm = arm_over_a_plank(&config);
    let out = grasp_onto_the_plank(&mut arm, Some(PLANK_TOP_M));
    let GraspOutcome::Done {
        protective_stop,
        force_stopped,
        ..
    } = out
    else {
        panic!("{out:?}");
    };
    let peak = arm.servo.link().peak_force_n;
    eprintln!("guarded: peak TCP force {peak:.1} N");
    assert!(force_stopped, "the guard must stop on the plank: {out:?}");
    assert!(!protective_stop, "no protective stop (peak {peak:.0} N)");
    assert!(
        peak > 30.0 && peak < limit_n,
        "peak TCP force {peak:.0} N: above the guard, under the {limit_n:.0} N limit"
    );
    let state = arm.servo.last_state().copied().expect("a state");
    let tool_z = arm
        .planner
        .kin
        .fk(&state.joint_positions_rad)
        .translation
        .vector
        .z;
    assert!(
        tool_z > 0.15,
        "the lift went on from the stop: tool at {tool_z:.3} m"
    );

    // Unguarded, the same grasp presses the plank until the robot's protective stop.
    config.controller.guard_force_n = 0.0;
    let mut arm = arm_over_a_plank(&config);
    let out = grasp_onto_the_plank(&mut arm, Some(PLANK_TOP_M));
    assert!(
        matches!(
            out,
            GraspOutcome::Done {
                protective_stop: true,
                force_stopped: false,
                ..
            }
        ),
        "{out:?}"
    );
    eprintln!(
        "unguarded: peak TCP force {:.1} N, protective stop",
        arm.servo.link().peak_force_n
    );
    assert!(arm.servo.link().peak_force_n > limit_n);
}

#[test]
fn the_force_a_guarded_stop_reaches_rises_with_the_guarded_speed() {
    // Blocks are rigid: what the stop reaches grows with the speed the contact is met at.
    // `cargo test --release -p qpick-system-tests --test guarded_moves -- --nocapture`
    // prints the table (the README's figures).
    let mut config = Config::default();
    config.robot.stop_on_object_force = true;
    config.controller.guard_force_n = 30.0;
    let mut peaks = Vec::new();
    for speed_m_s in [0.025, 0.05, 0.1] {
        config.controller.guarded_speed_m_s = speed_m_s;
        let mut arm = arm_over_a_plank(&config);
        let out = grasp_onto_the_plank(&mut arm, Some(PLANK_TOP_M));
        let peak = arm.servo.link().peak_force_n;
        let stopped = matches!(
            out,
            GraspOutcome::Done {
                protective_stop: true,
                ..
            }
        );
        eprintln!(
            "guarded speed {speed_m_s} m/s: peak TCP force {peak:.1} N, protective stop {stopped}"
        );
        peaks.push((peak, stopped));
    }
    assert!(
        peaks[0].0 < peaks[1].0 && peaks[1].0 < peaks[2].0,
        "{peaks:?}"
    );
    assert!(
        !peaks[0].1,
        "the default speed stops under the limit: {peaks:?}"
    );
}
