//! The 3D scene as Foxglove scene entities, world frame ("world", z up, the robot base at the
//! origin): the table and the bin from the config, the arm's links from forward kinematics
//! of the measured joint positions, the gripper's fingers at the measured width, the recent
//! tool path, the camera's depth as a coloured point cloud, and (sim only, labelled so) the
//! simulator's object boxes when a sim response carries them.

use std::collections::VecDeque;

use controller::kinematics::{Joints, Kinematics};
use foxglove::messages::{
    packed_element_field::NumericType, Color, CubePrimitive, LinePrimitive, PackedElementField,
    Point3, PointCloud, Pose, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3,
};
use ipc_types::config::Config;
use ipc_types::messages::{FrameHeader, ObjectTruth};
use nalgebra::UnitQuaternion;

pub const WORLD_FRAME: &str = "world";
/// Tool positions kept for the path.
const TOOL_PATH_POINTS: usize = 600;
/// Every how many pixels (each way) a camera pixel becomes a point.
const POINT_CLOUD_STRIDE: usize = 4;

fn push_f32(out: &mut Vec<u8>, v: f32) {
    out.extend_from_slice(&v.to_le_bytes());
}

pub fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn pose(p: [f64; 3], q: UnitQuaternion<f64>) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    })
}

fn cube(centre: [f64; 3], size: [f64; 3], color: Option<Color>) -> CubePrimitive {
    CubePrimitive {
        pose: pose(centre, UnitQuaternion::identity()),
        size: Some(Vector3 {
            x: size[0],
            y: size[1],
            z: size[2],
        }),
        color,
    }
}

fn point(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn entity(id: &str, ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(ns)),
        frame_id: WORLD_FRAME.into(),
        id: id.into(),
        ..Default::default()
    }
}

/// The table top, the pick workspace's outline and the bin (floor and four walls).
pub fn static_scene(config: &Config, ns: u64) -> SceneUpdate {
    let ws = &config.workspace;
    let b = ws.bounds;
    let table_z = config.controller.table_height_m;
    let mut table = entity("table", ns);
    table.cubes.push(cube(
        [
            0.5 * (b.x_min_m + b.x_max_m),
            0.5 * (b.y_min_m + b.y_max_m),
            table_z - 0.01,
        ],
        [
            b.x_max_m - b.x_min_m + 0.2,
            b.y_max_m - b.y_min_m + 0.2,
            0.02,
        ],
        rgba(0.55, 0.5, 0.45, 1.0),
    ));
    table.lines.push(LinePrimitive {
        r#type: foxglove::messages::line_primitive::Type::LineLoop as i32,
        thickness: 0.004,
        points: [
            [b.x_min_m, b.y_min_m],
            [b.x_max_m, b.y_min_m],
            [b.x_max_m, b.y_max_m],
            [b.x_min_m, b.y_max_m],
        ]
        .map(|[x, y]| point([x, y, table_z + 0.001]))
        .to_vec(),
        color: rgba(1.0, 1.0, 1.0, 1.0),
        ..Default::default()
    });
    let mut bin = entity("bin", ns);
    let [cx, cy] = ws.bin_center_m;
    let [sx, sy] = ws.bin_inner_size_m;
    let (h, t) = (ws.bin_wall_height_m, 0.01);
    let wall = rgba(0.3, 0.45, 0.7, 0.6);
    bin.cubes.push(cube(
        [cx, cy, table_z + 0.005],
        [sx, sy, 0.01],
        rgba(0.3, 0.45, 0.7, 1.0),
    ));
    for (centre, size) in [
        ([cx - 0.5 * (sx + t), cy], [t, sy + 2.0 * t]),
        ([cx + 0.5 * (sx + t), cy], [t, sy + 2.0 * t]),
        ([cx, cy - 0.5 * (sy + t)], [sx, t]),
        ([cx, cy + 0.5 * (sy + t)], [sx, t]),
    ] {
        bin.cubes.push(cube(
            [centre[0], centre[1], table_z + 0.5 * h],
            [size[0], size[1], h],
            wall,
        ));
    }
    SceneUpdate {
        entities: vec![table, bin],
        ..Default::default()
    }
}

/// The arm from its measured joints: links as thick lines through the DH frame origins, the
/// two fingers at the measured opening, and the tool path so far.
pub struct RobotScene {
    kinematics: Kinematics,
    tool_path: VecDeque<[f64; 3]>,
}

impl RobotScene {
    pub fn new(config: &Config) -> RobotScene {
        RobotScene {
            kinematics: Kinematics::from_config(&config.robot),
            tool_path: VecDeque::with_capacity(TOOL_PATH_POINTS),
        }
    }

    pub fn update(&mut self, q: &Joints, gripper_width_m: f64, ns: u64) -> SceneUpdate {
        let mut arm = entity("arm", ns);
        let origins = self.kinematics.frame_origins_m(q);
        let tool = self.kinematics.fk(q);
        let tcp = [tool.translation.x, tool.translation.y, tool.translation.z];
        let mut points: Vec<Point3> = origins.iter().map(|p| point(*p)).collect();
        // The flange to the finger base, 2 cm short of the tool centre.
        let base = tool * nalgebra::Point3::new(0.0, 0.0, -0.02);
        points.push(point([base.x, base.y, base.z]));
        arm.lines.push(LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
            thickness: 0.05,
            points,
            color: rgba(0.75, 0.78, 0.82, 1.0),
            ..Default::default()
        });
        // Fingers: 1 cm × 2 cm × 4 cm pads either side of the tool centre along the tool's x
        // axis (the closing axis).
        let rotation = tool.rotation;
        for side in [-1.0, 1.0] {
            let c = tool * nalgebra::Point3::new(side * (0.5 * gripper_width_m + 0.005), 0.0, 0.0);
            arm.cubes.push(CubePrimitive {
                pose: pose([c.x, c.y, c.z], rotation),
                size: Some(Vector3 {
                    x: 0.01,
                    y: 0.02,
                    z: 0.04,
                }),
                color: rgba(0.2, 0.2, 0.22, 1.0),
            });
        }
        if self.tool_path.len() == TOOL_PATH_POINTS {
            self.tool_path.pop_front();
        }
        self.tool_path.push_back(tcp);
        let mut path = entity("tool_path", ns);
        path.lines.push(LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
            thickness: 0.004,
            points: self.tool_path.iter().map(|p| point(*p)).collect(),
            color: rgba(1.0, 0.6, 0.1, 1.0),
            ..Default::default()
        });
        SceneUpdate {
            entities: vec![arm, path],
            ..Default::default()
        }
    }
}

/// The camera's depth back-projected into the world, every [`POINT_CLOUD_STRIDE`]th pixel,
/// coloured from the image: what the robot's perception sees, in 3D.
pub fn point_cloud(header: &FrameHeader, color: &[u8], depth_m: &[f32], ns: u64) -> PointCloud {
    let (w, h) = (header.width as usize, header.height as usize);
    let intrinsics = [header.fx, header.fy, header.cx, header.cy];
    let mut data = Vec::with_capacity((w / POINT_CLOUD_STRIDE) * (h / POINT_CLOUD_STRIDE) * 16);
    for v in (0..h).step_by(POINT_CLOUD_STRIDE) {
        for u in (0..w).step_by(POINT_CLOUD_STRIDE) {
            let z = depth_m[v * w + u] as f64;
            if !(z.is_finite() && z > 0.0) {
                continue;
            }
            let p = ipc_types::image_to_world(
                &header.camera_to_world,
                intrinsics,
                u as f64,
                v as f64,
                z,
            );
            for c in p {
                push_f32(&mut data, c as f32);
            }
            let i = 3 * (v * w + u);
            data.extend_from_slice(&[color[i], color[i + 1], color[i + 2], 255]);
        }
    }
    let field = |name: &str, offset: u32, ty: NumericType| PackedElementField {
        name: name.into(),
        offset,
        r#type: ty as i32,
    };
    PointCloud {
        timestamp: Some(stamp(ns)),
        frame_id: WORLD_FRAME.into(),
        pose: pose([0.0; 3], UnitQuaternion::identity()),
        point_stride: 16,
        fields: vec![
            field("x", 0, NumericType::Float32),
            field("y", 4, NumericType::Float32),
            field("z", 8, NumericType::Float32),
            field("red", 12, NumericType::Uint8),
            field("green", 13, NumericType::Uint8),
            field("blue", 14, NumericType::Uint8),
            field("alpha", 15, NumericType::Uint8),
        ],
        data: data.into(),
    }
}

/// **Sim-only** object boxes from a simulator response (ground truth, for looking at only).
pub fn sim_truth_objects(objects: &[ObjectTruth], ns: u64) -> SceneUpdate {
    let mut e = entity("sim_truth_objects", ns);
    for o in objects {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            o.orientation_xyzw[3] as f64,
            o.orientation_xyzw[0] as f64,
            o.orientation_xyzw[1] as f64,
            o.orientation_xyzw[2] as f64,
        ));
        e.cubes.push(CubePrimitive {
            pose: pose(o.position_m.map(|v| v as f64), q),
            size: Some(Vector3 {
                x: 2.0 * o.half_extents_m[0] as f64,
                y: 2.0 * o.half_extents_m[1] as f64,
                z: 2.0 * o.half_extents_m[2] as f64,
            }),
            color: rgba(0.9, 0.3, 0.9, 0.35),
        });
    }
    SceneUpdate {
        entities: vec![e],
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_point_cloud_puts_the_optical_axis_pixel_under_the_camera() {
        let header = crate::viewer::test_camera_header();
        let color = vec![7u8; 640 * 480 * 3];
        let mut depth = vec![0.7f32; 640 * 480];
        depth[0] = f32::NAN;
        let pc = point_cloud(&header, &color, &depth, 5);
        assert_eq!(pc.data.len(), (160 * 120 - 1) * 16);
        let f = |k: usize, off: usize| {
            f32::from_le_bytes(pc.data[k * 16 + off..k * 16 + off + 4].try_into().unwrap())
        };
        // Pixel (320, 240) is row 60, column 80 of the strided grid, minus the dropped first.
        let k = 60 * 160 + 80 - 1;
        assert!((f(k, 0) - 0.5).abs() < 1e-5 && f(k, 4).abs() < 1e-5 && f(k, 8).abs() < 1e-5);
        assert_eq!(pc.data[k * 16 + 12], 7);
    }

    #[test]
    fn the_arm_reaches_the_tool_and_the_path_grows() {
        let config = Config::default();
        let mut scene = RobotScene::new(&config);
        let q = config.robot.home_joint_positions_rad;
        let a = scene.update(&q, 0.05, 1);
        let b = scene.update(&q, 0.05, 2);
        assert_eq!(a.entities[0].lines[0].points.len(), 8);
        assert_eq!(a.entities[0].cubes.len(), 2);
        assert_eq!(a.entities[1].lines[0].points.len(), 1);
        assert_eq!(b.entities[1].lines[0].points.len(), 2);
        assert_eq!(static_scene(&config, 0).entities[1].cubes.len(), 5);
    }
}
