//! The rapier3d cell: table, bin, UR5 links (kinematic, placed from forward kinematics every
//! physics step), a force-limited parallel-jaw gripper and the blocks.

use std::collections::HashMap;

use ipc_types::config::Config;
use ipc_types::messages::ObjectTruth;
use ipc_types::WorkspaceBounds;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;

use crate::fk::{DhFrames, DhParams};
use crate::objects::{ShapeKind, COLORS};
use crate::scene::{Scene, SceneObject};

/// Table top extent (m, world frame); its top face is z = 0.
pub const TABLE_X_M: (f64, f64) = (-0.4, 1.0);
pub const TABLE_Y_M: (f64, f64) = (-0.8, 0.8);
const TABLE_THICKNESS_M: f32 = 0.05;
/// A floor below the table catches blocks that fall off (they count as "elsewhere").
const FLOOR_Z_M: f32 = -0.75;
/// Bin wall thickness (m).
const BIN_WALL_M: f32 = 0.01;
/// The UR5's reach (m, shoulder axis to flange).
pub const UR5_REACH_M: f64 = 0.85;

const PAD_THICKNESS_M: f32 = 0.003;
const FINGER_DENSITY: f32 = 2700.0;
/// Finger speed of the gripper's own controller (m/s per finger) and its position gain (1/s).
const FINGER_SPEED_M_S: f32 = 0.1;
const FINGER_GAIN: f32 = 20.0;
/// Motor damping (N·s/m): large enough that a blocked finger saturates at its force limit.
const FINGER_DAMPING: f32 = 4000.0;
/// Most force a finger motor may be asked for (N).
pub const GRIPPER_FORCE_MAX_N: f64 = 200.0;
/// Penetration of a kinematic link into the table or bin that counts as a collision (m): a
/// position-controlled rigid link pressed into a rigid table meets an unbounded force.
const LINK_PENETRATION_TOL_M: f32 = 0.002;
/// Capsule radii of links 1..=6.
const LINK_RADII_M: [f32; 6] = [0.06, 0.054, 0.045, 0.04, 0.04, 0.038];
/// Angular damping of the blocks (1/s): stands in for the rolling resistance rapier lacks, so
/// that a cylinder on its side stops within a few centimetres as a wooden one does.
const OBJECT_ANGULAR_DAMPING: f32 = 2.0;
/// Total kinetic energy (J) under which the blocks count as settled.
pub const SETTLED_KINETIC_ENERGY_J: f64 = 2e-4;
/// Mixed into a reset's seed for the draw of whether it is packed, and the packed layout.
const PACKED_RESET_STREAM: u64 = 0x7061_636b_6564;
/// Packed layouts drawn for a reset before it drops its blocks instead.
const PACKED_RESET_DRAWS: usize = 20;

const G_STATIC: Group = Group::GROUP_1;
const G_BASE: Group = Group::GROUP_2;
const G_ARM: Group = Group::GROUP_3;
const G_PALM: Group = Group::GROUP_4;
const G_FINGER: Group = Group::GROUP_5;
const G_OBJECT: Group = Group::GROUP_6;

const TABLE_COLOR: [u8; 3] = [64, 64, 68];
const BIN_COLOR: [u8; 3] = [205, 205, 200];
const ARM_COLOR: [u8; 3] = [175, 178, 185];
const PALM_COLOR: [u8; 3] = [45, 45, 48];
const FINGER_COLOR: [u8; 3] = [110, 110, 115];
const PAD_COLOR: [u8; 3] = [25, 25, 25];

/// One block in the world.
#[derive(Debug, Clone)]
pub struct Object {
    pub body: RigidBodyHandle,
    pub collider: ColliderHandle,
    pub shape: ShapeKind,
    pub color: [u8; 3],
    pub scale: f64,
}

/// Where the blocks are (evaluation only).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GroundTruth {
    pub total: u32,
    pub in_workspace: u32,
    pub in_bin: u32,
    pub elsewhere: u32,
}

/// A collision of the arm or gripper with the table or bin.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pub part: &'static str,
    pub detail: String,
}

/// The gripper as its own controller reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperStatus {
    pub width_m: f64,
    pub object_detected: bool,
    pub moving: bool,
}

#[derive(Debug, Clone, Copy)]
struct GripperCtl {
    target_width_m: f64,
    force_n: f64,
    width_m: f64,
    stall_ticks: u32,
    object_detected: bool,
    moving: bool,
}

/// Why the cell could not be built from a config.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    #[error("workspace.bin_center_m {center:?}: {reason}")]
    BadBin { center: [f64; 2], reason: String },
    #[error(
        "robot.tool_length_m {0}: must exceed robot.gripper_palm_height_m {1} m by at least 2 cm"
    )]
    BadToolLength(f64, f64),
}

/// Checks that the bin lies inside the UR5's reach, on the table, and clear of the workspace.
pub fn check_bin(config: &Config) -> Result<(), WorldError> {
    let w = &config.workspace;
    let [cx, cy] = w.bin_center_m;
    let [sx, sy] = w.bin_inner_size_m;
    let bad = |reason: String| WorldError::BadBin {
        center: w.bin_center_m,
        reason,
    };
    let (hx, hy) = (sx / 2.0 + BIN_WALL_M as f64, sy / 2.0 + BIN_WALL_M as f64);
    if !(sx > 0.1 && sy > 0.1) {
        return Err(bad(format!("inner size {sx}×{sy} m is too small")));
    }
    if cx - hx < TABLE_X_M.0
        || cx + hx > TABLE_X_M.1
        || cy - hy < TABLE_Y_M.0
        || cy + hy > TABLE_Y_M.1
    {
        return Err(bad("the bin is not on the table".into()));
    }
    let b = &w.bounds;
    let overlap =
        cx + hx > b.x_min_m && cx - hx < b.x_max_m && cy + hy > b.y_min_m && cy - hy < b.y_max_m;
    if overlap {
        return Err(bad("the bin overlaps the pick workspace".into()));
    }
    // Reach: the far inner corner, 0.25 m above the table, from the shoulder (z = d1).
    let d1 = ipc_types::robot_model::dh_table(config.robot.model).d[0];
    let far = ((cx.abs() + sx / 2.0).powi(2) + (cy.abs() + sy / 2.0).powi(2) + (0.25 - d1).powi(2))
        .sqrt();
    if far > UR5_REACH_M - 0.05 {
        return Err(bad(format!(
            "its far corner is {far:.3} m from the shoulder, beyond the UR5's reach of {UR5_REACH_M} m"
        )));
    }
    // Not under the robot base.
    if cx.abs() < hx + 0.1 && cy.abs() < hy + 0.1 {
        return Err(bad("the bin overlaps the robot base".into()));
    }
    Ok(())
}

/// The contract's code of a shape ([`ipc_types::messages::object_shape`]).
pub fn shape_code(shape: ShapeKind) -> u32 {
    use ipc_types::messages::object_shape as code;
    match shape {
        ShapeKind::Cube => code::CUBE,
        ShapeKind::Brick => code::BRICK,
        ShapeKind::Plank => code::PLANK,
        ShapeKind::Pillar => code::PILLAR,
        ShapeKind::Slab => code::SLAB,
        ShapeKind::Cylinder => code::CYLINDER,
        ShapeKind::Prism => code::PRISM,
        ShapeKind::HalfDisc => code::HALF_DISC,
    }
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn iso_to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

/// The simulated cell.
pub struct SimWorld {
    pub phys: PhysicsWorld,
    config: Config,
    dh: DhParams,
    statics: Vec<ColliderHandle>,
    links: [RigidBodyHandle; 6],
    /// Colliders of links 2..=6 (checked against the table and bin) and the palm.
    rigid_parts: Vec<(ColliderHandle, &'static str)>,
    palm: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    finger_colliders: Vec<ColliderHandle>,
    finger_joints: [ImpulseJointHandle; 2],
    objects: Vec<Object>,
    colors: HashMap<ColliderHandle, [u8; 3]>,
    q: [f64; 6],
    qd: [f64; 6],
    gripper: GripperCtl,
    steps_per_tick: usize,
    step_dt: f64,
    sim_time_ns: u64,
    tool_length_m: f64,
    /// Blocks [`SimWorld::log_blocks_leaving`] has reported since they were last inside.
    reported_out: std::collections::HashSet<usize>,
    /// The external contact force on the arm and gripper in the last tick (N, world axes):
    /// what a real UR's TCP force estimate reports ([`SimWorld::tool_contact_force_n`]).
    tool_force_n: [f64; 3],
}

impl SimWorld {
    /// Builds the cell with the arm at home and the gripper open, no blocks.
    pub fn new(config: &Config) -> Result<SimWorld, WorldError> {
        check_bin(config)?;
        let tool_length_m = config.robot.tool_length_m;
        let palm_height_m = config.robot.gripper_palm_height_m;
        if tool_length_m < palm_height_m + 0.02 {
            return Err(WorldError::BadToolLength(tool_length_m, palm_height_m));
        }
        let period = config.clock.servo_period_s();
        let steps_per_tick = ((period / config.sim.physics_dt_max_s) - 1e-9)
            .ceil()
            .max(1.0) as usize;
        let step_dt = period / steps_per_tick as f64;
        let mut phys = PhysicsWorld::new();
        phys.gravity = Vector::new(0.0, 0.0, -9.81);
        let ip = &mut phys.integration_parameters;
        ip.dt = step_dt as f32;
        ip.num_solver_iterations = config.sim.substeps as usize;
        ip.contact_softness.natural_frequency = config.sim.contact_natural_frequency_hz as f32;
        // Contacts are read as sensors (collision forces, finger stall): no stale distances.
        ip.contact_recycling = false;

        let dh = ipc_types::robot_model::dh_table(config.robot.model);
        let mut colors = HashMap::new();
        let with_kf = ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED;

        // Table, floor and bin.
        let mut statics = Vec::new();
        let ground = phys.insert_body(RigidBodyBuilder::fixed());
        let static_groups = groups(G_STATIC, G_ARM | G_PALM | G_FINGER | G_OBJECT);
        // The table and the bin's walls: fixed, with the objects' friction, touched by all.
        let mut insert_static = |phys: &mut PhysicsWorld, shape: ColliderBuilder, color| {
            let collider = shape
                .friction(config.sim.object_friction as f32)
                .collision_groups(static_groups)
                .active_collision_types(with_kf);
            let h = phys.insert_collider(collider, Some(ground));
            colors.insert(h, color);
            statics.push(h);
        };
        let table_hx = ((TABLE_X_M.1 - TABLE_X_M.0) / 2.0) as f32;
        let table_hy = ((TABLE_Y_M.1 - TABLE_Y_M.0) / 2.0) as f32;
        let table = ColliderBuilder::cuboid(table_hx, table_hy, TABLE_THICKNESS_M / 2.0)
            .translation(Vector::new(
                ((TABLE_X_M.0 + TABLE_X_M.1) / 2.0) as f32,
                ((TABLE_Y_M.0 + TABLE_Y_M.1) / 2.0) as f32,
                -TABLE_THICKNESS_M / 2.0,
            ));
        insert_static(&mut phys, table, TABLE_COLOR);
        let floor = ColliderBuilder::cuboid(5.0, 5.0, 0.05)
            .translation(Vector::new(0.0, 0.0, FLOOR_Z_M - 0.05))
            .collision_groups(groups(G_STATIC, G_OBJECT));
        phys.insert_collider(floor, Some(ground));
        let w = &config.workspace;
        let [bcx, bcy] = w.bin_center_m.map(|v| v as f32);
        let [bsx, bsy] = w.bin_inner_size_m.map(|v| v as f32);
        let bh = w.bin_wall_height_m as f32;
        let t = BIN_WALL_M;
        for (hx, hy, x, y) in [
            (bsx / 2.0 + t, t / 2.0, bcx, bcy + bsy / 2.0 + t / 2.0),
            (bsx / 2.0 + t, t / 2.0, bcx, bcy - bsy / 2.0 - t / 2.0),
            (t / 2.0, bsy / 2.0, bcx + bsx / 2.0 + t / 2.0, bcy),
            (t / 2.0, bsy / 2.0, bcx - bsx / 2.0 - t / 2.0, bcy),
        ] {
            let wall =
                ColliderBuilder::cuboid(hx, hy, bh / 2.0).translation(Vector::new(x, y, bh / 2.0));
            insert_static(&mut phys, wall, BIN_COLOR);
        }

        // Base (fixed on the table) and links 1..=6 (kinematic).
        let base = ColliderBuilder::cylinder(0.045, 0.075)
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .translation(Vector::new(0.0, 0.0, 0.045))
            .collision_groups(groups(G_BASE, G_OBJECT));
        let h = phys.insert_collider(base, Some(ground));
        colors.insert(h, ARM_COLOR);
        let home = config.robot.home_joint_positions_rad;
        let frames = dh.frames(&home);
        let mut links = [RigidBodyHandle::invalid(); 6];
        let mut rigid_parts = Vec::new();
        const LINK_NAMES: [&str; 6] = [
            "shoulder link",
            "upper arm",
            "forearm",
            "wrist 1",
            "wrist 2",
            "wrist 3",
        ];
        for i in 0..6 {
            let body = phys.insert_body(
                RigidBodyBuilder::kinematic_position_based().pose(iso_to_pose(&frames[i])),
            );
            links[i] = body;
            let p = dh.parent_origin_in_frame(i);
            let (member, filter) = if i == 0 {
                (G_BASE, G_OBJECT)
            } else {
                (G_ARM, G_STATIC | G_OBJECT)
            };
            let c = ColliderBuilder::capsule_from_endpoints(
                Vector::new(p.x as f32, p.y as f32, p.z as f32),
                Vector::ZERO,
                LINK_RADII_M[i],
            )
            .collision_groups(groups(member, filter))
            .active_collision_types(with_kf);
            let h = phys.insert_collider(c, Some(body));
            colors.insert(h, ARM_COLOR);
            if i > 0 {
                rigid_parts.push((h, LINK_NAMES[i]));
            }
        }

        // Gripper: kinematic palm on the flange, two fingers on prismatic joints.
        let flange = iso_to_pose(&frames[5]);
        let palm = phys.insert_body(RigidBodyBuilder::kinematic_position_based().pose(flange));
        let palm_h = palm_height_m as f32;
        let [palm_length, palm_width] = config.robot.gripper_palm_size_m.map(|v| v as f32);
        let pc = ColliderBuilder::cuboid(palm_length / 2.0, palm_width / 2.0, palm_h / 2.0)
            .translation(Vector::new(0.0, 0.0, palm_h / 2.0))
            .collision_groups(groups(G_PALM, G_STATIC | G_OBJECT))
            .active_collision_types(with_kf);
        let h = phys.insert_collider(pc, Some(palm));
        colors.insert(h, PALM_COLOR);
        rigid_parts.push((h, "gripper palm"));
        let finger_len = (tool_length_m - palm_height_m) as f32;
        let anchor = Vector::new(0.0, 0.0, palm_h + finger_len / 2.0);
        let half_open = (config.robot.gripper_max_width_m / 2.0) as f32;
        let finger_thickness = config.robot.gripper_finger_thickness_m as f32;
        let finger_width = config.robot.gripper_finger_width_m as f32;
        let mut fingers = [RigidBodyHandle::invalid(); 2];
        let mut finger_joints = [ImpulseJointHandle::invalid(); 2];
        let mut finger_colliders = Vec::new();
        for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
            let axis = Vector::new(sign, 0.0, 0.0);
            let local = Pose::from_translation(anchor + axis * half_open);
            let body = phys.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(flange * local)
                    .can_sleep(false),
            );
            let pad = ColliderBuilder::cuboid(
                PAD_THICKNESS_M / 2.0,
                finger_width / 2.0,
                finger_len / 2.0,
            )
            .translation(axis * (PAD_THICKNESS_M / 2.0))
            .friction(config.sim.finger_friction as f32)
            .density(FINGER_DENSITY)
            .collision_groups(groups(G_FINGER, G_STATIC | G_OBJECT));
            let back_t = finger_thickness - PAD_THICKNESS_M;
            let back = ColliderBuilder::cuboid(back_t / 2.0, finger_width / 2.0, finger_len / 2.0)
                .translation(axis * (PAD_THICKNESS_M + back_t / 2.0))
                .friction(0.3)
                .density(FINGER_DENSITY)
                .collision_groups(groups(G_FINGER, G_STATIC | G_OBJECT));
            let hp = phys.insert_collider(pad, Some(body));
            let hb = phys.insert_collider(back, Some(body));
            colors.insert(hp, PAD_COLOR);
            colors.insert(hb, FINGER_COLOR);
            finger_colliders.push(hp);
            finger_colliders.push(hb);
            let joint = PrismaticJointBuilder::new(axis)
                .local_anchor1(anchor)
                .local_anchor2(Vector::ZERO)
                .limits([0.0, half_open])
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, FINGER_DAMPING)
                .motor_max_force(config.robot.gripper_force_n as f32)
                .contacts_enabled(false);
            finger_joints[k] = phys.insert_impulse_joint(palm, body, joint);
            fingers[k] = body;
        }

        let mut world = SimWorld {
            phys,
            config: config.clone(),
            dh,
            statics,
            links,
            rigid_parts,
            palm,
            fingers,
            finger_colliders,
            finger_joints,
            objects: Vec::new(),
            colors,
            q: home,
            qd: [0.0; 6],
            gripper: GripperCtl {
                target_width_m: config.robot.gripper_max_width_m,
                force_n: config.robot.gripper_force_n,
                width_m: config.robot.gripper_max_width_m,
                stall_ticks: 0,
                object_detected: false,
                moving: false,
            },
            steps_per_tick,
            step_dt,
            sim_time_ns: 0,
            tool_length_m,
            reported_out: Default::default(),
            tool_force_n: [0.0; 3],
        };
        world.teleport_arm(home);
        Ok(world)
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    pub fn dh(&self) -> &DhParams {
        &self.dh
    }

    pub fn tool_length_m(&self) -> f64 {
        self.tool_length_m
    }

    pub fn joint_positions(&self) -> [f64; 6] {
        self.q
    }

    pub fn joint_velocities(&self) -> [f64; 6] {
        self.qd
    }

    pub fn sim_time_ns(&self) -> u64 {
        self.sim_time_ns
    }

    pub fn steps_per_tick(&self) -> usize {
        self.steps_per_tick
    }

    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Render colour of a collider, if it is part of the visible scene.
    pub fn collider_color(&self, h: ColliderHandle) -> Option<[u8; 3]> {
        self.colors.get(&h).copied()
    }

    /// Every collider that the camera sees, with its colour.
    pub fn visible_colliders(&self) -> impl Iterator<Item = (ColliderHandle, &Collider, [u8; 3])> {
        self.phys
            .colliders
            .iter()
            .filter_map(|(h, c)| self.colors.get(&h).map(|col| (h, c, *col)))
    }

    /// Places the arm (and the gripper with it) at `q` at once, at rest (resets only).
    pub fn teleport_arm(&mut self, q: [f64; 6]) {
        let frames = self.dh.frames(&q);
        for (i, f) in frames.iter().enumerate() {
            if let Some(b) = self.phys.bodies.get_mut(self.links[i]) {
                b.set_position(iso_to_pose(f), true);
            }
        }
        let flange = iso_to_pose(&frames[5]);
        let old_palm = self.phys.bodies.get(self.palm).map(|b| *b.position());
        if let Some(b) = self.phys.bodies.get_mut(self.palm) {
            b.set_position(flange, true);
        }
        if let Some(old) = old_palm {
            for f in self.fingers {
                if let Some(b) = self.phys.bodies.get_mut(f) {
                    let rel = old.inv_mul(b.position());
                    b.set_position(flange * rel, true);
                    b.set_linvel(Vector::ZERO, true);
                    b.set_angvel(Vector::ZERO, true);
                }
            }
        }
        self.q = q;
        self.qd = [0.0; 6];
    }

    /// Offset (m) of each finger pad from the gripper centre line.
    fn finger_offsets(&self) -> [f64; 2] {
        let Some(palm) = self.phys.bodies.get(self.palm) else {
            return [0.0; 2];
        };
        let mut out = [0.0; 2];
        for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
            if let Some(f) = self.phys.bodies.get(self.fingers[k]) {
                let rel = palm.position().inverse_transform_point(f.translation());
                out[k] = (rel.x * sign) as f64;
            }
        }
        out
    }

    /// Distance between the pads (m).
    pub fn gripper_width(&self) -> f64 {
        let [a, b] = self.finger_offsets();
        (a + b).max(0.0)
    }

    pub fn gripper_status(&self) -> GripperStatus {
        GripperStatus {
            width_m: self.gripper.width_m,
            object_detected: self.gripper.object_detected,
            moving: self.gripper.moving,
        }
    }

    /// Sets the gripper's target width (m) and squeeze force per finger (N); both clamped.
    pub fn set_gripper(&mut self, target_width_m: f64, force_n: f64) {
        let max_w = self.config.robot.gripper_max_width_m;
        self.gripper.target_width_m = if target_width_m.is_finite() {
            target_width_m.clamp(0.0, max_w)
        } else {
            self.gripper.target_width_m
        };
        self.gripper.force_n = if force_n.is_finite() && force_n > 0.0 {
            force_n.min(GRIPPER_FORCE_MAX_N)
        } else {
            self.config.robot.gripper_force_n
        };
    }

    fn drive_fingers(&mut self) {
        let offsets = self.finger_offsets();
        let half_target = (self.gripper.target_width_m / 2.0) as f32;
        let force = self.gripper.force_n as f32;
        for (k, offset) in offsets.iter().enumerate() {
            let err = half_target - *offset as f32;
            let v = (FINGER_GAIN * err).clamp(-FINGER_SPEED_M_S, FINGER_SPEED_M_S);
            if let Some(j) = self
                .phys
                .impulse_joints
                .get_mut(self.finger_joints[k], true)
            {
                j.data
                    .set_motor_velocity(JointAxis::LinX, v, FINGER_DAMPING)
                    .set_motor_max_force(JointAxis::LinX, force);
            }
        }
    }

    /// Advances one servo tick toward joint set-point `q_target` (linear within the tick).
    /// Returns the first collision of the arm or gripper with the table or bin, if any.
    pub fn step_tick(&mut self, q_target: [f64; 6]) -> Option<Collision> {
        let q0 = self.q;
        let n = self.steps_per_tick;
        let mut collision = None;
        let mut peak_force = [0.0; 3];
        for s in 1..=n {
            let f = s as f64 / n as f64;
            let mut q = [0.0; 6];
            for i in 0..6 {
                q[i] = q0[i] + (q_target[i] - q0[i]) * f;
            }
            self.place_arm_kinematic(&q);
            self.drive_fingers();
            self.phys.step();
            self.sim_time_ns += (self.step_dt * 1e9).round() as u64;
            if collision.is_none() {
                collision = self.check_collisions();
            }
            let f = self.external_force_n();
            if s == 1 || norm3(f) > norm3(peak_force) {
                peak_force = f;
            }
        }
        self.tool_force_n = peak_force;
        let period = self.config.clock.servo_period_s();
        for i in 0..6 {
            self.qd[i] = (q_target[i] - q0[i]) / period;
        }
        self.q = q_target;
        self.update_gripper_status(period);
        self.log_blocks_leaving();
        collision
    }

    /// Sim-only, for scoring and debugging: logs each block that leaves the workspace and the
    /// bin without the fingers on it (knocked or flung out, pressed through the table, or
    /// falling off a carried block), once, with where it went and what the gripper was doing.
    fn log_blocks_leaving(&mut self) {
        let mut newly_out = Vec::new();
        for (i, o) in self.objects.iter().enumerate() {
            let Some(b) = self.phys.bodies.get(o.body) else {
                continue;
            };
            let p = b.translation();
            let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
            if self.over_bin(x, y) || self.in_workspace_volume(x, y, z) {
                self.reported_out.remove(&i);
            } else if !self.reported_out.contains(&i) && !self.touches_fingers(o) {
                newly_out.push((i, [x, y, z], b.linvel()));
            }
        }
        if newly_out.is_empty() {
            return;
        }
        let tool = self.tool_pose().translation.vector;
        for (i, [x, y, z], v) in newly_out {
            self.reported_out.insert(i);
            tracing::info!(
                block = i,
                at_m = ?[x, y, z].map(|c| (c * 1000.0).round() / 1000.0),
                speed_m_s = (v.length() as f64 * 100.0).round() / 100.0,
                tool_m = ?[tool.x, tool.y, tool.z].map(|c| (c * 1000.0).round() / 1000.0),
                gripper_width_m = (self.gripper_width() * 1000.0).round() / 1000.0,
                "a block left the workspace, not in the fingers (sim truth, scoring only)"
            );
        }
    }

    fn place_arm_kinematic(&mut self, q: &[f64; 6]) {
        let frames = self.dh.frames(q);
        for (i, f) in frames.iter().enumerate() {
            if let Some(b) = self.phys.bodies.get_mut(self.links[i]) {
                b.set_next_kinematic_position(iso_to_pose(f));
            }
        }
        if let Some(b) = self.phys.bodies.get_mut(self.palm) {
            b.set_next_kinematic_position(iso_to_pose(&frames[5]));
        }
    }

    fn update_gripper_status(&mut self, period: f64) {
        let width = self.gripper_width();
        let speed = (width - self.gripper.width_m).abs() / period;
        self.gripper.width_m = width;
        let g = &mut self.gripper;
        if speed < 0.005 {
            g.stall_ticks = g.stall_ticks.saturating_add(1);
        } else {
            g.stall_ticks = 0;
        }
        let stalled = g.stall_ticks >= 3;
        if g.target_width_m < width - 0.003 {
            // Closing and not there: an object stopped the fingers once they stall.
            if stalled {
                g.object_detected = true;
            }
        } else if g.target_width_m > width + 0.003 {
            g.object_detected = false;
        } else if stalled {
            // Reached the target: nothing between the fingers stopped them.
            g.object_detected = false;
        }
        g.moving = !stalled;
    }

    fn is_static(&self, h: ColliderHandle) -> bool {
        self.statics.contains(&h)
    }

    fn check_collisions(&self) -> Option<Collision> {
        let limit = self.config.robot.collision_force_limit_n;
        for &c in &self.finger_colliders {
            for (pair, other) in self.static_contacts(c) {
                let force = pair.total_impulse_magnitude() as f64 / self.step_dt;
                if force > limit {
                    return Some(Collision {
                        part: "finger",
                        detail: format!(
                            "finger pressed on the {} with {force:.0} N (limit {limit:.0} N)",
                            self.static_name(other)
                        ),
                    });
                }
            }
        }
        // The arm is kinematic: it would press an object with any force. A real UR stops
        // above its force limit; so does this one when asked, for the fingers and every
        // rigid part.
        let object_force_stop = self.config.robot.stop_on_object_force;
        let parts = self
            .finger_colliders
            .iter()
            .map(|c| (*c, "finger"))
            .chain(self.rigid_parts.iter().copied())
            .filter(|_| object_force_stop);
        for (c, part) in parts {
            for (pair, other) in self.object_contacts(c) {
                let force = pair.total_impulse_magnitude() as f64 / self.step_dt;
                if force > limit {
                    return Some(Collision {
                        part,
                        detail: format!(
                            "{part} pressed object {other} with {force:.0} N (limit {limit:.0} N)"
                        ),
                    });
                }
            }
        }
        for &(c, part) in &self.rigid_parts {
            for (pair, other) in self.static_contacts(c) {
                let deepest = pair
                    .manifolds()
                    .iter()
                    .flat_map(|m| m.points.iter())
                    .map(|p| -p.dist)
                    .fold(0.0f32, f32::max);
                if deepest > LINK_PENETRATION_TOL_M {
                    return Some(Collision {
                        part,
                        detail: format!(
                            "{part} hit the {} ({:.1} mm deep: rigid contact, force above {limit:.0} N)",
                            self.static_name(other),
                            deepest * 1000.0
                        ),
                    });
                }
            }
        }
        None
    }

    /// The external contact force on the links, palm and fingers (N, world axes) in the last
    /// physics step: the vector sum of the normal contact impulses from blocks, table and bin
    /// over the step. The fingers' squeeze on a held block cancels out in the sum, as it does
    /// for a wrist force sensor; the weight of what is held does not.
    fn external_force_n(&self) -> [f64; 3] {
        let mut sum = [0.0f64; 3];
        let parts = self
            .finger_colliders
            .iter()
            .copied()
            .chain(self.rigid_parts.iter().map(|(c, _)| *c));
        for c in parts {
            for (pair, _) in self.contacts_of(c) {
                // The pair's impulse pushes collider1 along -normal and collider2 along it.
                let sign = if pair.collider1 == c { -1.0 } else { 1.0 };
                let impulse = pair.total_impulse();
                for (k, v) in [impulse.x, impulse.y, impulse.z].into_iter().enumerate() {
                    sum[k] += sign * v as f64 / self.step_dt;
                }
            }
        }
        sum
    }

    /// The external contact force on the arm and gripper (N, world axes), the largest of the
    /// last tick's physics steps: the reading a UR's TCP force estimate gives the controller
    /// (an ideal one: the real estimate, from joint currents, is noisy to a few newtons).
    pub fn tool_contact_force_n(&self) -> [f64; 3] {
        self.tool_force_n
    }

    /// Contact pairs of collider `c`, each with the other collider.
    fn contacts_of(
        &self,
        c: ColliderHandle,
    ) -> impl Iterator<Item = (&rapier3d::geometry::ContactPair, ColliderHandle)> + '_ {
        self.phys
            .narrow_phase
            .contact_pairs_with(c)
            .map(move |pair| {
                let other = if pair.collider1 == c {
                    pair.collider2
                } else {
                    pair.collider1
                };
                (pair, other)
            })
    }

    /// Contact pairs of collider `c` with the table or bin, each with the static collider.
    fn static_contacts(
        &self,
        c: ColliderHandle,
    ) -> impl Iterator<Item = (&rapier3d::geometry::ContactPair, ColliderHandle)> + '_ {
        self.contacts_of(c)
            .filter(|(_, other)| self.is_static(*other))
    }

    /// Contact pairs of collider `c` with a block, each with the block's index.
    fn object_contacts(
        &self,
        c: ColliderHandle,
    ) -> impl Iterator<Item = (&rapier3d::geometry::ContactPair, usize)> + '_ {
        self.contacts_of(c).filter_map(|(pair, other)| {
            self.objects
                .iter()
                .position(|o| o.collider == other)
                .map(|i| (pair, i))
        })
    }

    fn static_name(&self, h: ColliderHandle) -> &'static str {
        if self.statics.first() == Some(&h) {
            "table"
        } else {
            "bin"
        }
    }

    /// Removes every block.
    pub fn clear_objects(&mut self) {
        self.reported_out.clear();
        for o in std::mem::take(&mut self.objects) {
            self.colors.remove(&o.collider);
            self.phys.remove_body(o.body);
        }
    }

    fn object_collides(&self, shape: &dyn rapier3d::parry::shape::Shape, pose: &Pose) -> bool {
        use rapier3d::parry::query::intersection_test;
        let hit = |other_pose: &Pose, other: &dyn rapier3d::parry::shape::Shape| {
            intersection_test(pose, shape, other_pose, other)
                .map(|r| r.intersecting)
                .unwrap_or(false)
        };
        for &s in &self.statics {
            if let Some(c) = self.phys.colliders.get(s) {
                if hit(c.position(), c.shape()) {
                    return true;
                }
            }
        }
        for o in &self.objects {
            if let Some(c) = self.phys.colliders.get(o.collider) {
                if hit(c.position(), c.shape()) {
                    return true;
                }
            }
        }
        false
    }

    /// Adds a block at its pose, raised in 2 mm steps until it touches neither the table, the
    /// bin nor a block already placed. Returns its index.
    pub fn add_object(&mut self, obj: &SceneObject) -> usize {
        let (shape, local) = obj.shape.collider_shape(obj.scale);
        let rot = UnitQuaternion::from_euler_angles(
            obj.orientation_rpy[0],
            obj.orientation_rpy[1],
            obj.orientation_rpy[2],
        );
        let mut iso = Isometry3::from_parts(
            Vector3::new(obj.position_m[0], obj.position_m[1], obj.position_m[2]).into(),
            rot,
        );
        for _ in 0..1000 {
            if !self.object_collides(shape.as_ref(), &(iso_to_pose(&iso) * local)) {
                break;
            }
            iso.translation.vector.z += 0.002;
        }
        let body = self.phys.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(iso_to_pose(&iso))
                .angular_damping(OBJECT_ANGULAR_DAMPING),
        );
        let c = ColliderBuilder::new(shape)
            .position(local)
            .density(self.config.sim.object_density_kg_m3 as f32)
            .friction(self.config.sim.object_friction as f32)
            .collision_groups(groups(
                G_OBJECT,
                G_STATIC | G_BASE | G_ARM | G_PALM | G_FINGER | G_OBJECT,
            ));
        let collider = self.phys.insert_collider(c, Some(body));
        self.colors.insert(collider, obj.color);
        self.objects.push(Object {
            body,
            collider,
            shape: obj.shape,
            color: obj.color,
            scale: obj.scale,
        });
        self.objects.len() - 1
    }

    /// Steps physics with the arm held still for `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let ticks = (seconds / self.config.clock.servo_period_s()).ceil() as usize;
        let q = self.q;
        for _ in 0..ticks {
            let _ = self.step_tick(q);
        }
    }

    /// Total kinetic energy of the blocks (J).
    pub fn kinetic_energy(&self) -> f64 {
        self.objects
            .iter()
            .filter_map(|o| self.phys.bodies.get(o.body))
            .map(|b| b.kinetic_energy() as f64)
            .sum()
    }

    /// Steps until the blocks' kinetic energy stays under [`SETTLED_KINETIC_ENERGY_J`] for
    /// 0.1 s, at most `max_s` seconds. Returns the simulated seconds it took, or `None`.
    pub fn settle(&mut self, max_s: f64) -> Option<f64> {
        let period = self.config.clock.servo_period_s();
        let need = (0.1 / period).ceil() as usize;
        let mut calm = 0;
        let q = self.q;
        let mut t = 0.0;
        while t < max_s {
            let _ = self.step_tick(q);
            t += period;
            if self.kinetic_energy() < SETTLED_KINETIC_ENERGY_J {
                calm += 1;
                if calm >= need {
                    return Some(t);
                }
            } else {
                calm = 0;
            }
        }
        None
    }

    /// Clears the table and bin, puts the arm home, drops `count` random blocks one at a time
    /// above the workspace with random orientations, and lets them settle. A share
    /// `sim.packed_reset_fraction` of seeds lays the blocks out packed side by side instead
    /// ([`crate::packed::layout`]; dropped as usual where `count` blocks make no packed layout).
    /// Returns whether the blocks were laid out packed.
    pub fn reset_random(&mut self, seed: u64, count: usize) -> bool {
        self.reset_arm();
        if let Some(layout) = self.packed_reset_layout(seed, count) {
            for o in &layout {
                self.add_object(o);
            }
            self.settle(3.0);
            return true;
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let ws: WorkspaceBounds = self.config.workspace.bounds;
        let margin = 0.1;
        let tau = std::f64::consts::TAU;
        for _ in 0..count {
            let shape = ShapeKind::ALL[rng.random_range(0..ShapeKind::ALL.len())];
            let color = COLORS[rng.random_range(0..COLORS.len())];
            let obj = SceneObject {
                shape,
                position_m: [
                    rng.random_range(ws.x_min_m + margin..ws.x_max_m - margin),
                    rng.random_range(ws.y_min_m + margin..ws.y_max_m - margin),
                    0.12,
                ],
                orientation_rpy: [
                    rng.random_range(0.0..tau),
                    rng.random_range(0.0..tau),
                    rng.random_range(0.0..tau),
                ],
                color,
                scale: 1.0,
            };
            self.add_object(&obj);
            self.run_for(0.12);
        }
        self.settle(3.0);
        false
    }

    /// The packed layout a reset with `seed` lays out, if its draw (on a stream of its own, so
    /// that the drops of a fraction of 0 are those of before) asks for one.
    fn packed_reset_layout(&self, seed: u64, count: usize) -> Option<Vec<SceneObject>> {
        let fraction = self.config.sim.packed_reset_fraction;
        if fraction <= 0.0 {
            return None;
        }
        let mut rng = StdRng::seed_from_u64(seed ^ PACKED_RESET_STREAM);
        if !rng.random_bool(fraction.min(1.0)) {
            return None;
        }
        // A draw whose clusters found no room is followed by the next, as the packed suite's.
        (0..PACKED_RESET_DRAWS).find_map(|_| {
            crate::packed::layout(&self.config.workspace.bounds, count..=count, &mut rng)
        })
    }

    /// Clears, then places the scene's blocks in file order and lets them settle.
    pub fn load_scene(&mut self, scene: &Scene) {
        self.reset_arm();
        for obj in &scene.objects {
            self.add_object(obj);
        }
        self.settle(3.0);
    }

    fn reset_arm(&mut self) {
        self.clear_objects();
        let max_w = self.config.robot.gripper_max_width_m;
        let force = self.config.robot.gripper_force_n;
        self.set_gripper(max_w, force);
        self.teleport_arm(self.config.robot.home_joint_positions_rad);
        // Open the fingers fully, at rest.
        if let Some(palm) = self.phys.bodies.get(self.palm).map(|b| *b.position()) {
            let palm_height_m = self.config.robot.gripper_palm_height_m;
            let finger_len = (self.tool_length_m - palm_height_m) as f32;
            let anchor = Vector::new(0.0, 0.0, palm_height_m as f32 + finger_len / 2.0);
            for (k, sign) in [1.0f32, -1.0].into_iter().enumerate() {
                let local = Pose::from_translation(
                    anchor + Vector::new(sign, 0.0, 0.0) * (max_w / 2.0) as f32,
                );
                if let Some(b) = self.phys.bodies.get_mut(self.fingers[k]) {
                    b.set_position(palm * local, true);
                    b.set_linvel(Vector::ZERO, true);
                    b.set_angvel(Vector::ZERO, true);
                }
            }
        }
        self.gripper.width_m = max_w;
        self.gripper.object_detected = false;
        self.gripper.stall_ticks = 0;
    }

    /// Whether block `o` touches a finger (held, or pressed by one).
    fn touches_fingers(&self, o: &Object) -> bool {
        self.finger_colliders.iter().any(|&f| {
            self.contacts_of(f)
                .any(|(pair, other)| other == o.collider && pair.has_any_active_contact())
        })
    }

    /// Where the blocks are: inside the workspace volume, inside the bin, or elsewhere. In
    /// the bin: over its floor, inside its walls, and not in the fingers, however high the
    /// pile it rests on (a top that only counted up to 5 cm over the walls scored a block on a
    /// full bin's pile as lost: measured on `scenes/flat` dense-04, 2026-12-18).
    pub fn ground_truth(&self) -> GroundTruth {
        let mut gt = GroundTruth::default();
        for o in &self.objects {
            let Some(b) = self.phys.bodies.get(o.body) else {
                continue;
            };
            let p = b.translation();
            let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
            gt.total += 1;
            let in_bin = self.over_bin(x, y) && z >= -0.01 && !self.touches_fingers(o);
            if in_bin {
                gt.in_bin += 1;
            } else if self.in_workspace_volume(x, y, z) {
                gt.in_workspace += 1;
            } else {
                gt.elsewhere += 1;
                tracing::debug!(
                    position_m = ?[x, y, z],
                    over_bin = self.over_bin(x, y),
                    touches_fingers = self.touches_fingers(o),
                    "a block counted elsewhere (sim truth)"
                );
            }
        }
        gt
    }

    /// Whether world (x, y) lies over the bin's floor, inside its walls.
    fn over_bin(&self, x: f64, y: f64) -> bool {
        let w = &self.config.workspace;
        (x - w.bin_center_m[0]).abs() < w.bin_inner_size_m[0] / 2.0
            && (y - w.bin_center_m[1]).abs() < w.bin_inner_size_m[1] / 2.0
    }

    /// Whether world (x, y, z) lies inside the workspace volume.
    fn in_workspace_volume(&self, x: f64, y: f64, z: f64) -> bool {
        let ws = self.config.workspace.bounds;
        ws.contains_xy(x, y) && z >= ws.z_min_m && z <= ws.z_max_m
    }

    /// Every block's pose and local bounding-box half sizes, in world order (sim-only ground
    /// truth for evaluation and the oracle ceiling). The body frame is the block's frame,
    /// centred on its bounding box ([`ShapeKind::collider_shape`]).
    pub fn object_truth(&self) -> Vec<ObjectTruth> {
        self.objects
            .iter()
            .filter_map(|o| {
                let b = self.phys.bodies.get(o.body)?;
                let p = b.translation();
                let r = b.rotation();
                Some(ObjectTruth {
                    position_m: [p.x, p.y, p.z],
                    orientation_xyzw: [r.x, r.y, r.z, r.w],
                    half_extents_m: o.shape.size_m().map(|v| (v * o.scale / 2.0) as f32),
                    shape: shape_code(o.shape),
                    _pad: 0,
                })
            })
            .collect()
    }

    /// World pose of a block's body.
    pub fn object_pose(&self, index: usize) -> Option<Pose> {
        let o = self.objects.get(index)?;
        self.phys.bodies.get(o.body).map(|b| *b.position())
    }

    /// World pose of the tool frame (see `fk`).
    pub fn tool_pose(&self) -> Isometry3<f64> {
        crate::fk::tool_from_flange(&self.dh.flange(&self.q), self.tool_length_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_bin_is_valid_and_bad_bins_are_refused() {
        let config = Config::default();
        check_bin(&config).unwrap();
        let mut c = config.clone();
        c.workspace.bin_center_m = [0.5, 0.0];
        assert!(check_bin(&c).unwrap_err().to_string().contains("workspace"));
        c.workspace.bin_center_m = [0.0, -0.75];
        assert!(check_bin(&c).is_err());
    }

    #[test]
    fn shape_codes_name_the_shapes() {
        for k in ShapeKind::ALL {
            assert_eq!(
                ipc_types::messages::object_shape::name(shape_code(k)),
                k.name()
            );
        }
    }

    #[test]
    fn object_truth_reports_pose_and_scaled_half_extents() {
        let mut w = SimWorld::new(&Config::default()).unwrap();
        assert!(w.object_truth().is_empty());
        let obj = SceneObject {
            shape: ShapeKind::Brick,
            position_m: [0.5, 0.05, 0.2],
            orientation_rpy: [0.0, 0.0, 0.7],
            color: COLORS[0],
            scale: 1.5,
        };
        w.add_object(&obj);
        let t = w.object_truth();
        assert_eq!(t.len(), 1);
        let t = t[0];
        assert_eq!(t.shape, ipc_types::messages::object_shape::BRICK);
        assert_eq!(t.half_extents_m, [0.075, 0.0375, 0.0375]);
        for (got, want) in t.position_m.iter().zip(obj.position_m) {
            assert!((*got as f64 - want).abs() < 1e-6, "{t:?}");
        }
        let half = 0.35f32;
        let want = [0.0, 0.0, half.sin(), half.cos()];
        for (got, want) in t.orientation_xyzw.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{t:?}");
        }
    }

    #[test]
    fn empty_close_reports_zero_width_and_no_object() {
        let config = Config::default();
        let mut w = SimWorld::new(&config).unwrap();
        let q = w.joint_positions();
        w.run_for(0.2);
        assert!(
            (w.gripper_width() - 0.085).abs() < 1e-3,
            "{}",
            w.gripper_width()
        );
        w.set_gripper(0.0, 20.0);
        for _ in 0..200 {
            assert!(w.step_tick(q).is_none());
        }
        let s = w.gripper_status();
        assert!(s.width_m < 1e-3, "width {}", s.width_m);
        assert!(!s.object_detected);
        assert!(!s.moving);
    }

    /// Joint positions that put the closed gripper's tool centre at `z_m` over (0.5, 0) and
    /// drive the arm there in small steps; the first collision on the way, if any.
    fn lower_tool_to(
        w: &mut SimWorld,
        kin: &controller::kinematics::Kinematics,
        from_z_m: f64,
        to_z_m: f64,
    ) -> Option<Collision> {
        let steps = ((from_z_m - to_z_m) / 0.0004).ceil() as usize;
        for k in 0..=steps {
            let z = from_z_m + (to_z_m - from_z_m) * k as f64 / steps.max(1) as f64;
            let pose = controller::kinematics::GraspPose::new(0.5, 0.0, z, 0.0).isometry();
            let q = kin
                .ik_nearest(&pose, &w.joint_positions())
                .expect("reachable");
            if let Some(c) = w.step_tick(q) {
                return Some(c);
            }
        }
        None
    }

    /// A world with the arm over the workspace centre, 20 cm up, fingers closed.
    fn closed_gripper_over_centre(
        config: &Config,
    ) -> (SimWorld, controller::kinematics::Kinematics) {
        let kin = controller::kinematics::Kinematics::from_config(&config.robot);
        let mut w = SimWorld::new(config).unwrap();
        let above = controller::kinematics::GraspPose::new(0.5, 0.0, 0.2, 0.0).isometry();
        let target = kin.ik_nearest(&above, &w.joint_positions()).unwrap();
        let home = w.joint_positions();
        for k in 1..=300 {
            let f = k as f64 / 300.0;
            let q: [f64; 6] = std::array::from_fn(|i| home[i] + (target[i] - home[i]) * f);
            assert!(w.step_tick(q).is_none());
        }
        w.set_gripper(0.0, config.robot.gripper_force_n);
        w.run_for(0.5);
        (w, kin)
    }

    /// A plank (15 × 7.5 × 3.75 cm: too wide to tip) flat under the tool, settled.
    fn add_plank_under_tool(w: &mut SimWorld) {
        w.add_object(&SceneObject {
            shape: ShapeKind::Plank,
            position_m: [0.5, 0.0, 0.01875],
            orientation_rpy: [0.0; 3],
            color: COLORS[0],
            scale: 1.5,
        });
        w.run_for(0.5);
    }

    #[test]
    fn pressing_a_block_into_the_table_stops_above_the_force_limit() {
        let mut config = Config::default();
        config.robot.stop_on_object_force = true;
        let (mut w, kin) = closed_gripper_over_centre(&config);
        // Without a block, down to 2 cm over the table: nothing is touched.
        assert!(lower_tool_to(&mut w, &kin, 0.2, 0.02).is_none());
        assert!(lower_tool_to(&mut w, &kin, 0.02, 0.2).is_none());
        add_plank_under_tool(&mut w);
        let c = lower_tool_to(&mut w, &kin, 0.2, 0.02).expect("a protective stop");
        assert!(c.detail.contains("pressed object 0"), "{}", c.detail);
        let force: f64 = c
            .detail
            .split(" with ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap();
        assert!(force > config.robot.collision_force_limit_n, "{}", c.detail);

        // With the knob off (as before 2026-12-20) the same press goes on.
        let mut unbounded = Config::default();
        unbounded.robot.stop_on_object_force = false;
        let (mut w, kin) = closed_gripper_over_centre(&unbounded);
        add_plank_under_tool(&mut w);
        assert!(lower_tool_to(&mut w, &kin, 0.2, 0.02).is_none());
    }

    #[test]
    fn the_tcp_force_reads_a_press_upwards_and_is_zero_in_free_space() {
        let config = Config::default();
        let (mut w, kin) = closed_gripper_over_centre(&config);
        assert!(lower_tool_to(&mut w, &kin, 0.2, 0.05).is_none());
        assert_eq!(w.tool_contact_force_n(), [0.0; 3], "nothing touched yet");
        add_plank_under_tool(&mut w);
        // The closed fingertips 2 mm into the plank's top (3.75 cm): the plank pushes the
        // tool up, along +z, and hardly sideways.
        let mut pressed = [0.0; 3];
        for k in 0..20 {
            let z = 0.05 - (0.05 - 0.0355) * k as f64 / 19.0;
            let pose = controller::kinematics::GraspPose::new(0.5, 0.0, z, 0.0).isometry();
            let q = kin.ik_nearest(&pose, &w.joint_positions()).unwrap();
            w.step_tick(q);
            pressed = w.tool_contact_force_n();
        }
        assert!(pressed[2] > 10.0, "{pressed:?}");
        assert!(
            pressed[0].hypot(pressed[1]) < 0.2 * pressed[2],
            "{pressed:?}"
        );
    }
}
