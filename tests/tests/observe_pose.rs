//! The fast cycle's observe pose — over the bin, where the arm waits while the camera takes
//! the next frame — is out of the camera's view: the heightmap of an empty table is empty with
//! the arm there, while the same arm over the workspace shows up in it.

use controller::primitives::Arm;
use controller::servo::fake::FakeRobot;
use controller::trajectory::JointSample;
use ipc_types::Config;
use sim_server::camera::Camera;
use sim_server::world::SimWorld;

/// Heightmap cells standing more than 5 mm above the table with the arm at `q`.
fn occupied_cells_with_arm_at(config: &Config, q: [f64; 6]) -> usize {
    let mut world = SimWorld::new(config).expect("default cell");
    world.reset_random(3, 0);
    // The arm is kinematic: a few servo ticks at the same set-point bring it there.
    for _ in 0..5 {
        world.step_tick(q);
    }
    let mut camera = Camera::new(&config.camera);
    let layout = camera.layout();
    let header = camera.next_header(1, 1, 0);
    let (rgb, depth) = camera.render(&world);
    let mut payload = vec![0u8; layout.total_len];
    payload[..rgb.len()].copy_from_slice(rgb);
    payload[layout.depth_offset..].copy_from_slice(bytemuck_f32(depth));
    let hm = perception::project(
        &header,
        &payload,
        &config.workspace.bounds,
        config.workspace.cell_m,
    )
    .expect("projection");
    hm.depth.iter().filter(|h| **h > 0.005).count()
}

fn bytemuck_f32(v: &[f32]) -> &[u8] {
    ipc_types::transport::f32_as_bytes(v)
}

#[test]
fn the_arm_over_the_bin_is_out_of_the_cameras_view() {
    let config = Config::default();
    let arm = Arm::new(FakeRobot::for_config(&config), &config);
    let home = JointSample::at_rest(config.robot.home_joint_positions_rad);
    // A configuration over the workspace, wrist down, 15 cm up: the arm must be seen there.
    let over_ws = controller::kinematics::GraspPose::new(0.5, 0.0, 0.15, 0.0).isometry();
    let seen = arm
        .planner
        .kin
        .ik_nearest(&over_ws, &home.q)
        .expect("reachable");
    assert!(
        occupied_cells_with_arm_at(&config, seen) > 200,
        "the arm over the workspace must show in the heightmap (the test can fail)"
    );
    assert_eq!(occupied_cells_with_arm_at(&config, home.q), 0, "home");
    // Every drop point of the bin's grid (where the fast cycle waits).
    for index in 0..36 {
        let q = arm.bin_joints(index, &home).expect("bin reachable");
        let cells = occupied_cells_with_arm_at(&config, q);
        assert_eq!(cells, 0, "drop point {index}: {cells} cells show the arm");
    }
}
