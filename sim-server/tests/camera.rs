//! Camera frames of the simulated scene, and the home pose out of view.

use ipc_types::{transform_point, Config};
use sim_server::camera::Camera;
use sim_server::objects::{ShapeKind, COLORS};
use sim_server::scene::{Scene, SceneObject};
use sim_server::world::SimWorld;

/// Projects a world point into the image; `None` behind the camera.
fn project(config: &Config, c2w: &[f64; 16], p: [f64; 3]) -> Option<(f64, f64, f64)> {
    // Invert the rigid transform: p_cam = Rᵀ (p − t).
    let d = [p[0] - c2w[3], p[1] - c2w[7], p[2] - c2w[11]];
    let x = c2w[0] * d[0] + c2w[4] * d[1] + c2w[8] * d[2];
    let y = c2w[1] * d[0] + c2w[5] * d[1] + c2w[9] * d[2];
    let z = c2w[2] * d[0] + c2w[6] * d[1] + c2w[10] * d[2];
    (z > 0.0).then(|| {
        (
            config.camera.fx * x / z + config.camera.cx,
            config.camera.fy * y / z + config.camera.cy,
            z,
        )
    })
}

#[test]
fn a_cube_appears_where_it_stands_with_its_colour_and_depth() {
    let config = Config::default();
    let mut world = SimWorld::new(&config).unwrap();
    world.load_scene(&Scene {
        name: None,
        objects: vec![SceneObject {
            shape: ShapeKind::Cube,
            position_m: [0.55, 0.1, 0.025],
            orientation_rpy: [0.0; 3],
            color: COLORS[3],
            scale: 1.0,
        }],
    });
    let mut cam = Camera::new(&config.camera);
    let c2w = cam.camera_to_world();
    let header = cam.next_header(7, 1, 2);
    let layout = header.validate(cam.layout().total_len).unwrap();
    assert_eq!(header.trigger_id, 7);
    let (u, v, z) = project(&config, &c2w, [0.55, 0.1, 0.05]).unwrap();
    let (rgb, depth) = cam.render(&world);
    let i = v.round() as usize * layout.width + u.round() as usize;
    assert!(
        (depth[i] as f64 - z).abs() < 1e-3,
        "depth {} vs {z}",
        depth[i]
    );
    let px = &rgb[i * 3..i * 3 + 3];
    // Lit orange: red channel dominates blue.
    assert!(px[0] > px[2] + 60, "{px:?}");
    // Bare table elsewhere: depth to z = 0.
    let (u, v, z) = project(&config, &c2w, [0.35, -0.15, 0.0]).unwrap();
    let i = v.round() as usize * layout.width + u.round() as usize;
    assert!(
        (depth[i] as f64 - z).abs() < 1e-3,
        "table depth {} vs {z}",
        depth[i]
    );
    let p = transform_point(&c2w, [0.0, 0.0, 1.0]);
    assert!(p[2] < c2w[11], "camera looks down");
}

#[test]
fn home_pose_is_out_of_the_camera_view() {
    let config = Config::default();
    let world = SimWorld::new(&config).unwrap();
    let cam = Camera::new(&config.camera);
    let c2w = cam.camera_to_world();
    let mut checked = 0;
    // Every corner of every arm and gripper collider's bounding box lies outside the image.
    for (h, c, _) in world.visible_colliders() {
        let parent = c.parent();
        let is_robot = parent.is_some_and(|p| world.phys.bodies[p].is_kinematic())
            || parent.is_some_and(|p| {
                world.phys.bodies[p].is_dynamic()
                    && !world.objects().iter().any(|o| o.collider == h)
            });
        if !is_robot {
            continue;
        }
        let aabb = c.compute_aabb();
        for k in 0..8 {
            let p = [
                if k & 1 == 0 { aabb.mins.x } else { aabb.maxs.x } as f64,
                if k & 2 == 0 { aabb.mins.y } else { aabb.maxs.y } as f64,
                if k & 4 == 0 { aabb.mins.z } else { aabb.maxs.z } as f64,
            ];
            if let Some((u, v, _)) = project(&config, &c2w, p) {
                let inside = u >= 0.0
                    && u < config.camera.width as f64
                    && v >= 0.0
                    && v < config.camera.height as f64;
                assert!(!inside, "robot point {p:?} is in view at ({u:.0}, {v:.0})");
            }
            checked += 1;
        }
    }
    assert!(checked >= 8 * 9, "checked {checked} corners");
}

#[test]
fn snapshot_writes_colour_and_16_bit_depth_pngs() {
    let dir = std::env::temp_dir().join(format!("sim-snapshot-{}", std::process::id()));
    let scene =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/examples/sparse-01.toml");
    let (c, d) = sim_server::snapshot(&Config::default(), &scene, &dir).unwrap();
    let color = image::open(&c).unwrap();
    assert_eq!((color.width(), color.height()), (640, 480));
    let depth = image::open(&d).unwrap().into_luma16();
    // The table centre is 0.7 m away: 700 mm.
    let centre = depth.get_pixel(320, 240).0[0];
    assert!((650..=700).contains(&centre), "{centre}");
    std::fs::remove_dir_all(&dir).ok();
}
