//! In-process physics checks: pile settling and friction grasps.

use ipc_types::Config;
use sim_server::fk::{ik_near, tool_pose_down};
use sim_server::objects::{ShapeKind, COLORS};
use sim_server::scene::SceneObject;
use sim_server::world::{SimWorld, SETTLED_KINETIC_ENERGY_J};

/// An elbow-up, pointing-down seed facing the workspace (+x).
const ELBOW_UP_SEED: [f64; 6] = [
    std::f64::consts::PI,
    -1.3,
    1.6,
    -std::f64::consts::FRAC_PI_2 - 0.3,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
];

/// Moves the tool in a straight line (pointing down, yaw 0) to `to` over `seconds`.
fn move_tool(w: &mut SimWorld, from: [f64; 3], to: [f64; 3], seconds: f64) {
    let period = w.config().clock.servo_period_s();
    let ticks = (seconds / period).ceil() as usize;
    let mut q = w.joint_positions();
    for k in 1..=ticks {
        let f = k as f64 / ticks as f64;
        // Smooth (cosine) profile keeps accelerations small.
        let s = 0.5 - 0.5 * (std::f64::consts::PI * f).cos();
        let p: Vec<f64> = (0..3).map(|i| from[i] + (to[i] - from[i]) * s).collect();
        let target = tool_pose_down(p[0], p[1], p[2], 0.0);
        q = ik_near(w.dh(), w.tool_length_m(), &target, q).expect("reachable");
        if let Some(c) = w.step_tick(q) {
            panic!("collision while moving at {p:?}: {c:?}");
        }
    }
}

fn grasp_cube_and_lift(force_n: f64) -> (f64, f64, bool) {
    let config = Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    let cube = SceneObject {
        shape: ShapeKind::Cube,
        position_m: [0.5, 0.0, 0.025],
        orientation_rpy: [0.0; 3],
        color: COLORS[0],
        scale: 1.0,
    };
    w.add_object(&cube);
    w.settle(1.0);
    // Start above the cube (set-up only), then descend, close, lift 20 cm, hold 2 s.
    let above = [0.5, 0.0, 0.2];
    let grasp = [0.5, 0.0, 0.012];
    let lifted = [0.5, 0.0, 0.212];
    let q = ik_near(
        w.dh(),
        w.tool_length_m(),
        &tool_pose_down(above[0], above[1], above[2], 0.0),
        ELBOW_UP_SEED,
    )
    .unwrap();
    w.teleport_arm(q);
    w.run_for(0.2);
    move_tool(&mut w, above, grasp, 1.5);
    w.set_gripper(0.0, force_n);
    w.run_for(1.0);
    let in_tool = |w: &SimWorld| {
        let p = w.object_pose(0).unwrap().translation;
        let t = w.tool_pose().inverse() * nalgebra::Point3::new(p.x as f64, p.y as f64, p.z as f64);
        t.coords
    };
    let before = in_tool(&w);
    let detected = w.gripper_status().object_detected;
    move_tool(&mut w, grasp, lifted, 1.0);
    w.run_for(2.0);
    let after = in_tool(&w);
    let z = w.object_pose(0).unwrap().translation.z as f64;
    eprintln!(
        "force {force_n:.3} N: slip {:.4} m, cube z {z:.3} m, width {:.4} m, detected {detected}",
        (after - before).norm(),
        w.gripper_status().width_m
    );
    (
        (after - before).norm(),
        z,
        detected && w.gripper_status().object_detected,
    )
}

#[test]
fn cube_squeezed_at_default_force_stays_in_the_fingers() {
    let (slip, z, detected) = grasp_cube_and_lift(Config::default().robot.gripper_force_n);
    assert!(slip < 0.002, "slip {slip} m");
    assert!(z > 0.2, "lifted, z = {z}");
    assert!(detected, "object detected while held");
}

#[test]
fn cube_squeezed_below_weight_over_twice_mu_slips_out() {
    let config = Config::default();
    let mass = 0.05f64.powi(3) * config.sim.object_density_kg_m3;
    // rapier averages the two friction coefficients.
    let mu = (config.sim.finger_friction + config.sim.object_friction) / 2.0;
    let holding = mass * 9.81 / (2.0 * mu);
    let (slip, z, _) = grasp_cube_and_lift(0.5 * holding);
    assert!(slip > 0.05, "slip {slip} m");
    assert!(z < 0.1, "the cube fell, z = {z}");
}

#[test]
fn thirty_object_pile_settles_above_the_table() {
    let config = Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    w.reset_random(3, 30);
    let ke = w.kinetic_energy();
    assert!(ke < SETTLED_KINETIC_ENERGY_J, "kinetic energy {ke} J");
    assert_eq!(w.objects().len(), 30);
    for i in 0..30 {
        let p = w.object_pose(i).unwrap().translation;
        // Nothing inside or under the table: every centre above its top by at least the
        // smallest half-extent less a little contact penetration.
        assert!(p.z > 0.01, "object {i} at z = {}", p.z);
    }
    let gt = w.ground_truth();
    assert_eq!(gt.total, 30);
    assert!(gt.in_workspace >= 25, "{gt:?}");
}

#[test]
fn a_packed_reset_lays_every_block_flat_against_a_neighbour_and_a_drop_does_not() {
    let mut config = Config::default();
    config.sim.packed_reset_fraction = 1.0;
    let mut packed = SimWorld::new(&config).unwrap();
    config.sim.packed_reset_fraction = 0.0;
    let mut dropped = SimWorld::new(&config).unwrap();
    // Centre-to-centre distance to the nearest other block, per block (m).
    let nearest = |w: &SimWorld| -> Vec<f64> {
        let n = w.objects().len();
        let c: Vec<_> = (0..n)
            .map(|i| w.object_pose(i).unwrap().translation)
            .collect();
        (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| j != i)
                    .map(|j| {
                        let d = c[i] - c[j];
                        (d.x * d.x + d.y * d.y).sqrt() as f64
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    };
    let mut loose_drops = 0;
    for seed in [1, 2, 3] {
        packed.reset_random(seed, 10);
        let gt = packed.ground_truth();
        assert_eq!((gt.total, gt.in_workspace), (10, 10), "seed {seed}: {gt:?}");
        for (i, d) in nearest(&packed).into_iter().enumerate() {
            // Rows of 5 cm wide blocks: a neighbour's centre 5 cm away (a little more where
            // a 5 × 5 row meets a 10 × 5 one), and every block still flat on the table.
            assert!(
                d < 0.08,
                "seed {seed}: block {i} has no neighbour within 8 cm ({d} m)"
            );
            let z = packed.object_pose(i).unwrap().translation.z;
            assert!(
                z < 0.06,
                "seed {seed}: block {i} is not lying flat (z = {z} m)"
            );
        }
        dropped.reset_random(seed, 10);
        loose_drops += nearest(&dropped).into_iter().filter(|&d| d >= 0.08).count();
    }
    // The same seeds dropped as the paper drops them leave blocks apart.
    assert!(
        loose_drops > 0,
        "every dropped block lay within 8 cm of another"
    );
}

#[test]
fn fingers_driven_into_the_table_trigger_a_collision() {
    let config = Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    let q = ik_near(
        w.dh(),
        w.tool_length_m(),
        &tool_pose_down(0.5, 0.0, 0.05, 0.0),
        ELBOW_UP_SEED,
    )
    .unwrap();
    w.teleport_arm(q);
    w.run_for(0.1);
    let period = config.clock.servo_period_s();
    let mut q = w.joint_positions();
    let mut hit = None;
    // Descend at 5 cm/s to 3 cm below the table top.
    for k in 1..=(1.6 / period) as usize {
        let z = 0.05 - 0.05 * k as f64 * period;
        q = ik_near(
            w.dh(),
            w.tool_length_m(),
            &tool_pose_down(0.5, 0.0, z, 0.0),
            q,
        )
        .unwrap();
        if let Some(c) = w.step_tick(q) {
            hit = Some((z, c));
            break;
        }
    }
    let (z, c) = hit.expect("a collision");
    assert!(z < 0.0 && z > -0.01, "fingertips at {z}");
    assert!(c.detail.contains("table"), "{c:?}");
}

#[test]
fn a_block_resting_on_a_full_bins_pile_is_in_the_bin() {
    let config = Config::default();
    let mut w = SimWorld::new(&config).unwrap();
    let [cx, cy] = config.workspace.bin_center_m;
    // A column of four cubes in the bin: the top one's centre is 17.5 cm up, well over the
    // 8 cm walls.
    for k in 0..4 {
        w.add_object(&SceneObject {
            shape: ShapeKind::Cube,
            position_m: [cx, cy, 0.025 + 0.05 * k as f64 + 0.001 * k as f64],
            orientation_rpy: [0.0, 0.0, 0.0],
            color: COLORS[0],
            scale: 1.0,
        });
    }
    // And one on the table beside the bin: not in it.
    w.add_object(&SceneObject {
        shape: ShapeKind::Cube,
        position_m: [cx + 0.3, cy, 0.025],
        orientation_rpy: [0.0, 0.0, 0.0],
        color: COLORS[1],
        scale: 1.0,
    });
    w.run_for(0.5);
    let top = w.object_pose(3).unwrap().translation;
    assert!(top.z > 0.15, "the column fell: top at z = {}", top.z);
    let gt = w.ground_truth();
    assert_eq!(
        (gt.in_bin, gt.elsewhere, gt.in_workspace),
        (4, 1, 0),
        "{gt:?}"
    );
}
