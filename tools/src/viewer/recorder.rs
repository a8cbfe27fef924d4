//! What the viewer logs, as Foxglove channels on one context: every sink attached to that
//! context (an MCAP file, the live WebSocket server) receives the same messages. Each
//! `on_*` method turns one bus message into its channels' messages; the topics are public
//! so that a test can look for them in a recording.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use foxglove::messages::{
    Color, ImageAnnotations, JointState, JointStates, Point2, PointsAnnotation, RawImage,
    SceneUpdate, TextAnnotation,
};
use foxglove::{Channel, Context};
use ipc_types::config::Config;
use ipc_types::messages::{
    outcome, primitive, FrameHeader, HeightmapHeader, ProposalHeader, RobotState, ServoCommand,
    SimControlResponse, Transition, WorkspaceBounds,
};

use super::episode_gif::EpisodeGif;
use super::qmap_image::{self, DrawnGrasp};
use super::scene::{self, stamp, RobotScene};
use crate::profile::STAGES;

pub const CAMERA_COLOR: &str = "/camera/color";
pub const CAMERA_DEPTH: &str = "/camera/depth";
pub const CAMERA_POINTS: &str = "/camera/points";
pub const HEIGHTMAP_COLOR: &str = "/heightmap/color";
pub const HEIGHTMAP_DEPTH: &str = "/heightmap/depth";
pub const QMAP_OVERLAY: &str = "/qmap/overlay";
pub const QMAP_ANNOTATIONS: &str = "/qmap/annotations";
/// Prefix of the per-rotation maps (`/qmap/rotation_00` …), logged on request.
pub const QMAP_ROTATION: &str = "/qmap/rotation_";
pub const PROPOSAL: &str = "/inference/proposal";
pub const ACTION: &str = "/learning/action";
pub const TRANSITION: &str = "/learning/transition";
pub const JOINT_STATES: &str = "/robot/joint_states";
pub const GRIPPER: &str = "/robot/gripper";
pub const SCENE_STATIC: &str = "/scene/static";
pub const SCENE_ROBOT: &str = "/scene/robot";
/// Sim-only: the simulator's object boxes (ground truth, never read by a policy).
pub const SCENE_SIM_TRUTH: &str = "/scene/sim_truth";
pub const STAGE_LATENCY: &str = "/profile/stage_latency";

/// Robot states are logged at this simulated rate at most (the servo runs at 125–500 Hz).
const ROBOT_LOG_PERIOD_NS: u64 = 40_000_000;
/// Window of the rolling success rate (the paper's 200 attempts).
const ROLLING_WINDOW: usize = 200;
/// Heightmaps kept for the Q-map overlays of proposals that follow them.
const KEPT_HEIGHTMAPS: usize = 4;
/// Up-scaling of the heightmap-sized images (2 mm cells → 3 pixels each).
const OVERLAY_SCALE: u32 = 3;

#[derive(foxglove::Encode)]
struct ProposalMsg {
    frame_id: u64,
    rotation_index: u32,
    row: u32,
    col: u32,
    yaw_rad: f64,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    q: f32,
    max_q: f32,
}

#[derive(foxglove::Encode)]
struct ActionMsg {
    iteration: u64,
    frame_id: u64,
    rotation_index: u32,
    row: u32,
    col: u32,
    yaw_rad: f64,
    explored: bool,
}

#[derive(foxglove::Encode)]
struct TransitionMsg {
    iteration: u64,
    reward: f32,
    predicted_q: f32,
    next_max_q: f32,
    epsilon: f32,
    contact: bool,
    held: bool,
    placed: bool,
    unexecutable: bool,
    explored: bool,
    reset_after: bool,
    /// Grasp success over the last (up to) 200 attempts, as in `training.csv`.
    rolling_success: f64,
    rolling_attempts: u32,
}

#[derive(foxglove::Encode)]
struct GripperMsg {
    width_m: f64,
    object_detected: bool,
    moving: bool,
    sim_time_s: f64,
}

#[derive(foxglove::Encode)]
struct StageLatencyMsg {
    frame_id: u64,
    capture_to_frame_published_ms: f64,
    frame_to_heightmap_ms: f64,
    heightmap_to_qmaps_ms: f64,
    qmaps_to_proposal_received_ms: f64,
    proposal_to_first_setpoint_ms: f64,
    capture_to_first_setpoint_ms: f64,
}

/// What to log beyond the defaults.
#[derive(Debug, Clone, Copy)]
pub struct RecordOptions {
    /// Every rotation's Q-map, not only the chosen one.
    pub all_rotations: bool,
    /// Images (camera, point cloud, heightmaps, Q-maps) for every Nth camera frame only;
    /// scalars, actions and transitions always.
    pub image_every: u64,
    /// Keep camera pictures for the episode GIF.
    pub gif: bool,
}

/// Messages logged per stream, for the summary and the tests.
#[derive(Debug, Clone, Default, serde::Serialize, PartialEq, Eq)]
pub struct StreamCounts {
    pub camera_frames: u64,
    pub heightmaps: u64,
    pub qmap_overlays: u64,
    pub proposals: u64,
    pub actions: u64,
    pub transitions: u64,
    pub robot_states: u64,
    pub stage_latencies: u64,
}

struct KeptHeightmap {
    frame_id: u64,
    workspace: WorkspaceBounds,
    cell_m: f64,
    rows: usize,
    cols: usize,
    color: Vec<u8>,
    depth_m: Vec<f32>,
}

pub struct Recorder {
    options: RecordOptions,
    camera_color: Channel<RawImage>,
    camera_depth: Channel<RawImage>,
    camera_points: Channel<foxglove::messages::PointCloud>,
    heightmap_color: Channel<RawImage>,
    heightmap_depth: Channel<RawImage>,
    qmap_overlay: Channel<RawImage>,
    qmap_annotations: Channel<ImageAnnotations>,
    qmap_rotations: Vec<Channel<RawImage>>,
    proposal: Channel<ProposalMsg>,
    action: Channel<ActionMsg>,
    transition: Channel<TransitionMsg>,
    joint_states: Channel<JointStates>,
    gripper: Channel<GripperMsg>,
    scene_robot: Channel<SceneUpdate>,
    scene_sim_truth: Channel<SceneUpdate>,
    stage_latency: Channel<StageLatencyMsg>,
    robot: RobotScene,
    table_height_m: f64,
    heightmaps: VecDeque<KeptHeightmap>,
    /// Proposals by frame, for placing the executed action of a transition.
    proposed_at: HashMap<u64, ProposalHeader>,
    last_robot_log_ns: Option<u64>,
    latency_logged_for: Option<u64>,
    rolling: VecDeque<bool>,
    transitions_seen: HashSet<u64>,
    image_frame_ids: VecDeque<u64>,
    pub gif: Option<EpisodeGif>,
    pub counts: StreamCounts,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn raw_image(width: u32, height: u32, encoding: &str, step: u32, data: Vec<u8>) -> RawImage {
    RawImage {
        timestamp: Some(stamp(now_ns())),
        frame_id: String::new(),
        width,
        height,
        encoding: encoding.into(),
        step,
        data: data.into(),
    }
}

/// Rows of a heightmap-frame array, flipped so that +y is up in the picture.
fn flipped_rows<T: Copy>(values: &[T], rows: usize, row_len: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(values.len());
    for r in (0..rows).rev() {
        out.extend_from_slice(&values[r * row_len..(r + 1) * row_len]);
    }
    out
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

impl Recorder {
    /// Creates the channels on `ctx` and logs the static scene.
    pub fn new(ctx: &Arc<Context>, config: &Config, options: RecordOptions) -> Recorder {
        let channel = |topic: &str| ctx.channel_builder(topic);
        let rotations = config.model.num_rotations as usize;
        let scene_static: Channel<SceneUpdate> = channel(SCENE_STATIC).build();
        scene_static.log(&scene::static_scene(config, now_ns()));
        Recorder {
            options,
            camera_color: channel(CAMERA_COLOR).build(),
            camera_depth: channel(CAMERA_DEPTH).build(),
            camera_points: channel(CAMERA_POINTS).build(),
            heightmap_color: channel(HEIGHTMAP_COLOR).build(),
            heightmap_depth: channel(HEIGHTMAP_DEPTH).build(),
            qmap_overlay: channel(QMAP_OVERLAY).build(),
            qmap_annotations: channel(QMAP_ANNOTATIONS).build(),
            qmap_rotations: match options.all_rotations {
                true => (0..rotations)
                    .map(|r| channel(&format!("{QMAP_ROTATION}{r:02}")).build())
                    .collect(),
                false => Vec::new(),
            },
            proposal: channel(PROPOSAL).build(),
            action: channel(ACTION).build(),
            transition: channel(TRANSITION).build(),
            joint_states: channel(JOINT_STATES).build(),
            gripper: channel(GRIPPER).build(),
            scene_robot: channel(SCENE_ROBOT).build(),
            scene_sim_truth: channel(SCENE_SIM_TRUTH)
                .add_metadata("sim_only", "ground truth; never read by a policy")
                .build(),
            stage_latency: channel(STAGE_LATENCY).build(),
            robot: RobotScene::new(config),
            table_height_m: config.controller.table_height_m,
            heightmaps: VecDeque::new(),
            proposed_at: HashMap::new(),
            last_robot_log_ns: None,
            latency_logged_for: None,
            rolling: VecDeque::with_capacity(ROLLING_WINDOW),
            transitions_seen: HashSet::new(),
            image_frame_ids: VecDeque::new(),
            gif: options.gif.then(EpisodeGif::default),
            counts: StreamCounts::default(),
        }
    }

    fn images_for(&self, frame_id: u64) -> bool {
        self.image_frame_ids.contains(&frame_id)
    }

    /// A camera frame: colour, depth and the point cloud (every `image_every`th frame).
    pub fn on_frame(&mut self, h: &FrameHeader, color: &[u8], depth_m: &[f32]) {
        self.counts.camera_frames += 1;
        if let Some(gif) = self.gif.as_mut() {
            gif.add_frame(h, color);
        }
        if !(self.counts.camera_frames - 1).is_multiple_of(self.options.image_every.max(1)) {
            return;
        }
        if self.image_frame_ids.len() == 8 {
            self.image_frame_ids.pop_front();
        }
        self.image_frame_ids.push_back(h.frame_id);
        let (w, ht) = (h.width, h.height);
        self.camera_color
            .log(&raw_image(w, ht, "rgb8", 3 * w, color.to_vec()));
        self.camera_depth
            .log(&raw_image(w, ht, "32FC1", 4 * w, f32_bytes(depth_m)));
        self.camera_points
            .log(&scene::point_cloud(h, color, depth_m, now_ns()));
    }

    pub fn on_heightmap(&mut self, h: &HeightmapHeader, color: &[u8], depth_m: &[f32]) {
        self.counts.heightmaps += 1;
        let (rows, cols) = (h.rows as usize, h.cols as usize);
        if self.images_for(h.source_frame_id) {
            let (w, ht) = (cols as u32, rows as u32);
            self.heightmap_color.log(&raw_image(
                w,
                ht,
                "rgb8",
                3 * w,
                flipped_rows(color, rows, 3 * cols),
            ));
            self.heightmap_depth.log(&raw_image(
                w,
                ht,
                "32FC1",
                4 * w,
                f32_bytes(&flipped_rows(depth_m, rows, cols)),
            ));
        }
        if self.heightmaps.len() == KEPT_HEIGHTMAPS {
            self.heightmaps.pop_front();
        }
        self.heightmaps.push_back(KeptHeightmap {
            frame_id: h.source_frame_id,
            workspace: h.workspace,
            cell_m: h.cell_m,
            rows,
            cols,
            color: color.to_vec(),
            depth_m: depth_m.to_vec(),
        });
    }

    /// A proposal: its figures, and (for image frames) the chosen rotation's Q-map over the
    /// colour heightmap with the proposed grasp and a colour bar.
    pub fn on_proposal(&mut self, h: &ProposalHeader, qmaps: &[f32]) {
        self.counts.proposals += 1;
        self.proposal.log(&ProposalMsg {
            frame_id: h.source_frame_id,
            rotation_index: h.rotation_index,
            row: h.row,
            col: h.col,
            yaw_rad: h.yaw_rad,
            x_m: h.position_m[0],
            y_m: h.position_m[1],
            z_m: h.position_m[2],
            q: h.q,
            max_q: h.max_q,
        });
        if self.proposed_at.len() > 64 {
            self.proposed_at.clear();
        }
        self.proposed_at.insert(h.source_frame_id, *h);
        if !self.images_for(h.source_frame_id) {
            return;
        }
        let Some(hm) = self
            .heightmaps
            .iter()
            .find(|k| k.frame_id == h.source_frame_id)
        else {
            return;
        };
        let cells = hm.rows * hm.cols;
        let r = h.rotation_index as usize;
        if qmaps.len() < (r + 1) * cells || h.rows as usize != hm.rows || h.cols as usize != hm.cols
        {
            return;
        }
        let grasp = DrawnGrasp {
            row: h.row as usize,
            col: h.col as usize,
            yaw_rad: h.yaw_rad,
        };
        let map = &qmaps[r * cells..(r + 1) * cells];
        let o = qmap_image::render(&hm.color, map, hm.rows, hm.cols, Some(grasp), OVERLAY_SCALE);
        let (w, ht) = (o.image.width(), o.image.height());
        self.qmap_overlay
            .log(&raw_image(w, ht, "rgb8", 3 * w, o.image.into_raw()));
        let text = |y: f64, s: String| TextAnnotation {
            timestamp: Some(stamp(now_ns())),
            position: Some(Point2 {
                x: o.map_width_px as f64 - 4.0,
                y,
            }),
            text: s,
            font_size: 14.0,
            text_color: Some(Color {
                r: 1.0,
                g: 1.0,
                b: 1.0,
                a: 1.0,
            }),
            background_color: Some(Color {
                r: 0.0,
                g: 0.0,
                b: 0.0,
                a: 0.6,
            }),
            ..Default::default()
        };
        let mut annotations = ImageAnnotations {
            timestamp: Some(stamp(now_ns())),
            texts: vec![
                text(16.0, format!("Q max {:.3}", o.q_max)),
                text(ht as f64 - 6.0, format!("Q min {:.3}", o.q_min)),
                text(
                    34.0,
                    format!(
                        "rotation {} / {} ({:.0}°)",
                        r,
                        h.num_rotations,
                        h.yaw_rad.to_degrees()
                    ),
                ),
            ],
            ..Default::default()
        };
        annotations.points.push(PointsAnnotation {
            timestamp: Some(stamp(now_ns())),
            r#type: foxglove::messages::points_annotation::Type::Points as i32,
            points: vec![Point2 {
                x: (h.col as f64 + 0.5) * OVERLAY_SCALE as f64,
                y: (hm.rows as f64 - h.row as f64 - 0.5) * OVERLAY_SCALE as f64,
            }],
            outline_color: Some(Color {
                r: 1.0,
                g: 0.2,
                b: 0.2,
                a: 1.0,
            }),
            thickness: 8.0,
            ..Default::default()
        });
        self.qmap_annotations.log(&annotations);
        self.counts.qmap_overlays += 1;
        for (k, channel) in self.qmap_rotations.iter().enumerate() {
            if qmaps.len() < (k + 1) * cells {
                break;
            }
            let m = &qmaps[k * cells..(k + 1) * cells];
            let o = qmap_image::render(&hm.color, m, hm.rows, hm.cols, None, 1);
            let (w, ht) = (o.image.width(), o.image.height());
            channel.log(&raw_image(w, ht, "rgb8", 3 * w, o.image.into_raw()));
        }
    }

    /// A finished action: the executed action, its transition (reward, outcome, rolling
    /// success) and, for the GIF, its mark on the frame it was chosen in.
    pub fn on_transition(&mut self, t: &Transition) {
        // The controller resends a transition until the learner acknowledges it (in eval no
        // learner does): one iteration is one action, as the learner counts them.
        if !self.transitions_seen.insert(t.iteration) {
            return;
        }
        let a = t.action;
        let yaw = self.proposed_at.get(&t.frame_id_s).map_or(0.0, |p| {
            ipc_types::rotation_to_yaw(
                a.rotation_index as usize,
                p.num_rotations as usize,
                p.rotation_span_deg,
            )
        });
        self.action.log(&ActionMsg {
            iteration: t.iteration,
            frame_id: t.frame_id_s,
            rotation_index: a.rotation_index,
            row: a.row,
            col: a.col,
            yaw_rad: yaw,
            explored: t.outcome & outcome::EXPLORED != 0,
        });
        self.counts.actions += 1;
        let success = t.outcome & outcome::PLACED != 0;
        if self.rolling.len() == ROLLING_WINDOW {
            self.rolling.pop_front();
        }
        self.rolling.push_back(success);
        let placed = self.rolling.iter().filter(|s| **s).count();
        let flag = |f: u32| t.outcome & f != 0;
        self.transition.log(&TransitionMsg {
            iteration: t.iteration,
            reward: t.reward,
            predicted_q: t.predicted_q,
            next_max_q: t.next_max_q,
            epsilon: t.epsilon,
            contact: flag(outcome::CONTACT),
            held: flag(outcome::HELD),
            placed: flag(outcome::PLACED),
            unexecutable: flag(outcome::INVALID),
            explored: flag(outcome::EXPLORED),
            reset_after: flag(outcome::RESET_AFTER),
            rolling_success: placed as f64 / self.rolling.len() as f64,
            rolling_attempts: self.rolling.len() as u32,
        });
        self.counts.transitions += 1;
        if let Some(gif) = self.gif.as_mut() {
            let table_z = self.table_height_m;
            let position = self
                .heightmaps
                .iter()
                .find(|k| k.frame_id == t.frame_id_s)
                .map(|hm| {
                    let (row, col) = (a.row as usize, a.col as usize);
                    let (x, y) = ipc_types::pixel_to_world(&hm.workspace, hm.cell_m, row, col);
                    let height = hm.depth_m.get(row * hm.cols + col).copied().unwrap_or(0.0);
                    [x, y, table_z + height as f64]
                });
            if let Some(p) = position {
                if a.is_push() {
                    let direction = primitive::push_direction_rad(a.primitive, yaw);
                    gif.mark_push(t.frame_id_s, p, direction);
                } else {
                    gif.mark_grasp(t.frame_id_s, p, yaw, t.outcome);
                }
            }
        }
    }

    /// Robot state: joints, gripper and the arm in 3D, at most every 40 ms of robot time.
    pub fn on_robot_state(&mut self, s: &RobotState) {
        if let Some(last) = self.last_robot_log_ns {
            if s.sim_time_ns >= last && s.sim_time_ns - last < ROBOT_LOG_PERIOD_NS {
                return;
            }
        }
        self.last_robot_log_ns = Some(s.sim_time_ns);
        const NAMES: [&str; 6] = [
            "shoulder_pan",
            "shoulder_lift",
            "elbow",
            "wrist_1",
            "wrist_2",
            "wrist_3",
        ];
        self.joint_states.log(&JointStates {
            timestamp: Some(stamp(now_ns())),
            joints: NAMES
                .iter()
                .enumerate()
                .map(|(i, n)| JointState {
                    name: (*n).into(),
                    position: Some(s.joint_positions_rad[i]),
                    velocity: Some(s.joint_velocities_rad_s[i]),
                    ..Default::default()
                })
                .collect(),
        });
        self.gripper.log(&GripperMsg {
            width_m: s.gripper_width_m,
            object_detected: s.gripper_object_detected != 0,
            moving: s.gripper_moving != 0,
            sim_time_s: s.sim_time_ns as f64 * 1e-9,
        });
        self.scene_robot.log(&self.robot.update(
            &s.joint_positions_rad,
            s.gripper_width_m,
            now_ns(),
        ));
        self.counts.robot_states += 1;
    }

    /// The first set-point of a frame's motion closes its stamps: every stage's latency.
    pub fn on_servo_command(&mut self, c: &ServoCommand) {
        if c.stamps.first_setpoint_ns == 0 || self.latency_logged_for == Some(c.source_frame_id) {
            return;
        }
        self.latency_logged_for = Some(c.source_frame_id);
        let ms: Vec<f64> = STAGES
            .iter()
            .map(|(_, from, to)| to(&c.stamps).saturating_sub(from(&c.stamps)) as f64 / 1e6)
            .collect();
        self.stage_latency.log(&StageLatencyMsg {
            frame_id: c.source_frame_id,
            capture_to_frame_published_ms: ms[0],
            frame_to_heightmap_ms: ms[1],
            heightmap_to_qmaps_ms: ms[2],
            qmaps_to_proposal_received_ms: ms[3],
            proposal_to_first_setpoint_ms: ms[4],
            capture_to_first_setpoint_ms: ms[5],
        });
        self.counts.stage_latencies += 1;
    }

    /// Sim-only object boxes, whenever a simulator response carries them.
    pub fn on_sim_response(&mut self, r: &SimControlResponse) {
        let n = (r.object_count as usize).min(r.objects.len());
        if n > 0 {
            self.scene_sim_truth
                .log(&scene::sim_truth_objects(&r.objects[..n], now_ns()));
        }
    }
}
