//! The simulator moves the arm's links and the controller plans with its own closed-form
//! kinematics; both read one DH table (`ipc_types::robot_model`) and one tool length (the
//! config). Their tool poses must agree everywhere, or a planned grasp lands elsewhere.

use controller::kinematics::Kinematics;
use ipc_types::config::{RobotConfig, RobotModel};
use proptest::prelude::*;
use sim_server::fk::{tool_from_flange, DhFrames};

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 200,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        ..ProptestConfig::default()
    })]
    #[test]
    fn simulator_and_controller_agree_on_the_tool_pose(
        q in proptest::array::uniform6(-3.1f64..3.1),
        ur5e in any::<bool>(),
    ) {
        let robot = RobotConfig {
            model: if ur5e { RobotModel::Ur5e } else { RobotModel::Ur5 },
            ..RobotConfig::default()
        };
        let planned = Kinematics::from_config(&robot).fk(&q);
        let table = ipc_types::robot_model::dh_table(robot.model);
        let simulated = tool_from_flange(&table.flange(&q), robot.tool_length_m);
        let dp = (planned.translation.vector - simulated.translation.vector).norm();
        let dr = planned.rotation.angle_to(&simulated.rotation);
        prop_assert!(dp < 1e-9 && dr < 1e-9, "q {q:?}: {dp} m, {dr} rad apart");
    }
}
