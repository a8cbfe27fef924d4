//! Every message of the system. All are `#[repr(C)]`, `ZeroCopySend`, fixed-size and free of
//! pointers; large images travel as a byte slice behind a header, laid out by the `*Layout`
//! helpers below so that producer and consumer agree on offsets.

use iceoryx2::prelude::ZeroCopySend;

use crate::conventions::NUM_JOINTS;

/// Stage stamps (monotonic ns) of everything derived from one camera frame; 0 = not passed yet.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct StageStamps {
    /// Exposure time of the camera frame (sim: when the scene was rendered).
    pub capture_ns: u64,
    /// When sim-server (or a camera driver) published the frame.
    pub frame_published_ns: u64,
    /// When perception published the heightmap.
    pub heightmap_published_ns: u64,
    /// When inference published the Q-maps and proposal.
    pub qmaps_published_ns: u64,
    /// When the controller received the proposal.
    pub proposal_received_ns: u64,
    /// When the controller sent the first servo set-point of the resulting motion.
    pub first_setpoint_ns: u64,
}

impl StageStamps {
    /// The stamps in pipeline order, with their stage names.
    pub fn ordered(&self) -> [(&'static str, u64); 6] {
        [
            ("capture", self.capture_ns),
            ("frame_published", self.frame_published_ns),
            ("heightmap_published", self.heightmap_published_ns),
            ("qmaps_published", self.qmaps_published_ns),
            ("proposal_received", self.proposal_received_ns),
            ("first_setpoint", self.first_setpoint_ns),
        ]
    }
}

/// Axis-aligned workspace volume in the world frame (m).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceBounds {
    pub x_min_m: f64,
    pub x_max_m: f64,
    pub y_min_m: f64,
    pub y_max_m: f64,
    /// Points below this height (m, world z) are not part of the scene.
    pub z_min_m: f64,
    /// Points above this height (m, world z) are ignored (e.g. the arm).
    pub z_max_m: f64,
}

impl Default for WorkspaceBounds {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Request for one camera frame (controller → camera).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct CameraTrigger {
    /// Echoed in the frame header so the requester can match the answer.
    pub trigger_id: u64,
    pub stamp_ns: u64,
}

/// Colour encoding codes of [`FrameHeader::color_encoding`].
pub const COLOR_ENCODING_RGB8: u32 = 1;
/// Depth encoding codes of [`FrameHeader::depth_encoding`]: f32 metres along the optical axis
/// (z of the optical frame, not the ray length); 0, NaN or ∞ = no return.
pub const DEPTH_ENCODING_F32_M: u32 = 1;

/// Header of an RGB-D frame; the payload is `[u8]` laid out by [`FrameLayout`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct FrameHeader {
    /// Increases by one per rendered frame of one camera process.
    pub frame_id: u64,
    /// The [`CameraTrigger::trigger_id`] this frame answers (0: free-running).
    pub trigger_id: u64,
    pub stamps: StageStamps,
    /// Simulated time of the capture (ns since the sim started); 0 on real hardware.
    pub sim_time_ns: u64,
    /// Pinhole intrinsics (pixels).
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera-to-world pose, 4 × 4 row-major (m); see `conventions`.
    pub camera_to_world: [f64; 16],
    pub width: u32,
    pub height: u32,
    pub color_encoding: u32,
    pub depth_encoding: u32,
}

/// Byte layout of a frame payload: RGB8 rows (`width·height·3` bytes), padding to 4 bytes,
/// then f32 depth rows (native endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    pub width: usize,
    pub height: usize,
    pub depth_offset: usize,
    pub total_len: usize,
}

impl FrameLayout {
    pub fn new(width: usize, height: usize) -> Self {
        let color_len = width * height * 3;
        let depth_offset = color_len.div_ceil(4) * 4;
        Self {
            width,
            height,
            depth_offset,
            total_len: depth_offset + width * height * 4,
        }
    }

    pub fn color_len(&self) -> usize {
        self.width * self.height * 3
    }
}

/// Why a message was rejected by [`FrameHeader::validate`] or [`HeightmapHeader::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MessageError {
    #[error("{message}: field `{field}` is {found}, expected {expected}")]
    BadField {
        message: &'static str,
        field: &'static str,
        found: String,
        expected: String,
    },
}

fn bad(
    message: &'static str,
    field: &'static str,
    found: impl ToString,
    expected: impl ToString,
) -> MessageError {
    MessageError::BadField {
        message,
        field,
        found: found.to_string(),
        expected: expected.to_string(),
    }
}

impl FrameHeader {
    /// Checks the header against the payload length: sizes, encodings, intrinsics and pose.
    pub fn validate(&self, payload_len: usize) -> Result<FrameLayout, MessageError> {
        const M: &str = "camera frame";
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(bad(
                M,
                "width×height",
                format!("{}×{}", self.width, self.height),
                "1..=8192 each",
            ));
        }
        if self.color_encoding != COLOR_ENCODING_RGB8 {
            return Err(bad(
                M,
                "color_encoding",
                self.color_encoding,
                COLOR_ENCODING_RGB8,
            ));
        }
        if self.depth_encoding != DEPTH_ENCODING_F32_M {
            return Err(bad(
                M,
                "depth_encoding",
                self.depth_encoding,
                DEPTH_ENCODING_F32_M,
            ));
        }
        for (field, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(M, field, v, "a finite focal length > 0 px"));
            }
        }
        for (field, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(bad(M, field, v, "a finite principal point"));
            }
        }
        if !crate::conventions::pose_is_valid(&self.camera_to_world) {
            return Err(bad(
                M,
                "camera_to_world",
                format!("{:?}", self.camera_to_world),
                "a finite 4×4 pose with last row 0 0 0 1",
            ));
        }
        let layout = FrameLayout::new(self.width as usize, self.height as usize);
        if payload_len != layout.total_len {
            return Err(bad(M, "payload length", payload_len, layout.total_len));
        }
        Ok(layout)
    }
}

/// Why the robot entered protective stop ([`RobotState::protective_stop_reason`]).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtectiveStopReason {
    None = 0,
    JointPositionLimit = 1,
    JointVelocityLimit = 2,
    JointAccelerationLimit = 3,
    Collision = 4,
    InvalidCommand = 5,
    JointJerkLimit = 6,
}

impl ProtectiveStopReason {
    pub fn from_code(code: u32) -> Option<Self> {
        use ProtectiveStopReason::*;
        [
            None,
            JointPositionLimit,
            JointVelocityLimit,
            JointAccelerationLimit,
            Collision,
            InvalidCommand,
            JointJerkLimit,
        ]
        .into_iter()
        .find(|r| *r as u32 == code)
    }
}

/// Robot state at the servo rate (robot → controller).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotState {
    /// Servo tick this state closes (increments by one per tick).
    pub tick: u64,
    /// When the state was published (monotonic ns).
    pub stamp_ns: u64,
    /// Simulated time (ns since start); 0 on real hardware.
    pub sim_time_ns: u64,
    /// Tick of the last servo command applied (0: none yet).
    pub applied_command_tick: u64,
    /// Stamp of that command as sent, for command-to-state latency.
    pub applied_command_stamp_ns: u64,
    pub joint_positions_rad: [f64; NUM_JOINTS],
    pub joint_velocities_rad_s: [f64; NUM_JOINTS],
    /// Distance between the finger pads (m), 0..=0.085.
    pub gripper_width_m: f64,
    /// 1 when the fingers stopped before reaching their target while closing (an object is held).
    pub gripper_object_detected: u8,
    /// 1 while the fingers are still moving toward their target.
    pub gripper_moving: u8,
    /// 1 while in protective stop: commands are ignored until cleared.
    pub protective_stop: u8,
    pub _pad: [u8; 5],
    /// A [`ProtectiveStopReason`] code.
    pub protective_stop_reason: u32,
    /// Servo ticks in which no fresh command arrived in time (realtime clock only).
    pub late_commands: u32,
    /// Servo period (ns) the robot runs at.
    pub servo_period_ns: u64,
}

/// One servo set-point (controller → robot).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct ServoCommand {
    /// The robot tick this set-point is for (the state's `tick` + 1).
    pub tick: u64,
    pub stamp_ns: u64,
    pub joint_positions_rad: [f64; NUM_JOINTS],
    /// Target finger-pad distance (m), 0..=0.085.
    pub gripper_target_width_m: f64,
    /// Maximum squeeze force of each finger (N).
    pub gripper_force_n: f64,
    /// Frame the current motion derives from (0: none), with its stage stamps.
    pub source_frame_id: u64,
    pub stamps: StageStamps,
}

/// Robot-side requests that a real UR also offers (robot dashboard), not sim-only.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotRequestKind {
    ClearProtectiveStop = 1,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotRequest {
    pub request_id: u64,
    /// A [`RobotRequestKind`] code.
    pub kind: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotResponse {
    pub request_id: u64,
    pub ok: u8,
    pub _pad: [u8; 7],
    pub error: FixedText,
}

/// A NUL-padded UTF-8 text of at most 255 bytes (paths and error messages).
#[repr(C)]
#[derive(Clone, Copy, ZeroCopySend)]
pub struct FixedText {
    pub len: u32,
    pub bytes: [u8; 252],
}

impl Default for FixedText {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; 252],
        }
    }
}

impl std::fmt::Debug for FixedText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl FixedText {
    /// Stores `text`, cut at a character boundary if longer than the capacity.
    pub fn new(text: &str) -> Self {
        let mut out = Self::default();
        let mut end = text.len().min(out.bytes.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        out.bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        out.len = end as u32;
        out
    }

    /// The text, or "" if the bytes are not valid UTF-8 (a corrupt message).
    pub fn as_str(&self) -> &str {
        let len = (self.len as usize).min(self.bytes.len());
        std::str::from_utf8(&self.bytes[..len]).unwrap_or("")
    }
}

/// Header of a heightmap; the payload is `[u8]` laid out by [`HeightmapLayout`].
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct HeightmapHeader {
    /// The camera frame it was projected from.
    pub source_frame_id: u64,
    pub trigger_id: u64,
    pub stamps: StageStamps,
    pub workspace: WorkspaceBounds,
    /// Cell edge (m).
    pub cell_m: f64,
    pub rows: u32,
    pub cols: u32,
}

/// Byte layout of a heightmap payload: RGB8 colour `rows·cols·3`, pad to 4, then f32 depth
/// (m above the table, 0 = empty), both row-major with row 0 at `y_min`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeightmapLayout {
    pub rows: usize,
    pub cols: usize,
    pub depth_offset: usize,
    pub total_len: usize,
}

impl HeightmapLayout {
    pub fn new(rows: usize, cols: usize) -> Self {
        let color_len = rows * cols * 3;
        let depth_offset = color_len.div_ceil(4) * 4;
        Self {
            rows,
            cols,
            depth_offset,
            total_len: depth_offset + rows * cols * 4,
        }
    }
}

impl HeightmapHeader {
    pub fn validate(&self, payload_len: usize) -> Result<HeightmapLayout, MessageError> {
        const M: &str = "heightmap";
        if self.rows == 0 || self.cols == 0 || self.rows > 4096 || self.cols > 4096 {
            return Err(bad(
                M,
                "rows×cols",
                format!("{}×{}", self.rows, self.cols),
                "1..=4096 each",
            ));
        }
        if !(self.cell_m.is_finite() && self.cell_m > 0.0) {
            return Err(bad(M, "cell_m", self.cell_m, "a finite cell size > 0 m"));
        }
        let layout = HeightmapLayout::new(self.rows as usize, self.cols as usize);
        if payload_len != layout.total_len {
            return Err(bad(M, "payload length", payload_len, layout.total_len));
        }
        Ok(layout)
    }
}

/// Header of a grasp proposal; the payload is the Q-maps as f32 bytes,
/// `num_rotations × rows × cols`, each map in the unrotated heightmap frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct ProposalHeader {
    pub source_frame_id: u64,
    pub trigger_id: u64,
    pub stamps: StageStamps,
    /// Best action: rotation index, heightmap row and column.
    pub rotation_index: u32,
    pub num_rotations: u32,
    pub row: u32,
    pub col: u32,
    /// Angle covered by the rotations (180 or 360 degrees).
    pub rotation_span_deg: f64,
    /// The gripper yaw (rad) the rotation means.
    pub yaw_rad: f64,
    /// World position of the cell centre (m); z = table + heightmap depth there.
    pub position_m: [f64; 3],
    /// Q at the proposed action.
    pub q: f32,
    /// Max Q over all actions (equal to `q` for a greedy proposal): the future value of the
    /// previous transition.
    pub max_q: f32,
    pub rows: u32,
    pub cols: u32,
}

impl ProposalHeader {
    pub fn qmaps_len(&self) -> usize {
        self.num_rotations as usize * self.rows as usize * self.cols as usize * 4
    }
}

/// A grasp action in heightmap terms.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct Action {
    pub rotation_index: u32,
    pub row: u32,
    pub col: u32,
    pub _pad: u32,
}

/// Outcome flags of a [`Transition`].
pub mod outcome {
    /// The gripper reported an object at some moment during the close or lift.
    pub const CONTACT: u32 = 1 << 0;
    /// Judged held after the lift (width and object-detected flag).
    pub const HELD: u32 = 1 << 1;
    /// Released above the bin while still held.
    pub const PLACED: u32 = 1 << 2;
    /// Held after the lift but lost before the bin.
    pub const SLIPPED: u32 = 1 << 3;
    /// The target was unreachable or outside the workspace: nothing moved.
    pub const INVALID: u32 = 1 << 4;
    /// The action came from exploration, not the greedy policy.
    pub const EXPLORED: u32 = 1 << 5;
    /// The depth heightmap changed between s and s′.
    pub const SCENE_CHANGED: u32 = 1 << 6;
    /// A protective stop ended the primitive.
    pub const PROTECTIVE_STOP: u32 = 1 << 7;
    /// The scene was reset after this transition (s′ starts a new episode).
    pub const RESET_AFTER: u32 = 1 << 8;
}

/// One learning transition (controller → learner).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct Transition {
    /// Training iteration, from 0; the learner ignores duplicates by this number.
    pub iteration: u64,
    pub frame_id_s: u64,
    pub frame_id_s_next: u64,
    pub action: Action,
    /// 0, 0.5 or 1.
    pub reward: f32,
    /// Q predicted at the action when it was chosen.
    pub predicted_q: f32,
    /// Max Q of s′ (the future value), as proposed for s′.
    pub next_max_q: f32,
    /// Exploration rate in force when the action was chosen.
    pub epsilon: f32,
    /// Bit set of [`outcome`] flags.
    pub outcome: u32,
    pub _pad: u32,
    pub stamp_ns: u64,
}

/// The learner's acknowledgement: every transition with `iteration < persisted_through` is
/// durable in the session and need not be resent.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct TransitionAck {
    pub persisted_through: u64,
    pub trained_updates: u64,
    pub last_loss: f32,
    pub _pad: u32,
    pub stamp_ns: u64,
}

/// Sim-only control requests (`sim/control`): a real driver does not offer this service.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimRequestKind {
    /// Drop `object_count` random objects with `seed` after clearing the table and bin.
    Reset = 1,
    /// Clear, then load the scene file at `path`.
    LoadScene = 2,
    /// Report where the objects are: counts, and each object's pose and size (evaluation and
    /// the oracle ceiling only).
    GroundTruth = 3,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct SimControlRequest {
    pub request_id: u64,
    /// A [`SimRequestKind`] code.
    pub kind: u32,
    pub object_count: u32,
    pub seed: u64,
    pub path: FixedText,
}

/// Most objects a [`SimControlResponse`] reports one by one ([`SimControlResponse::objects`]).
pub const MAX_TRUTH_OBJECTS: usize = 64;

/// Shape codes of [`ObjectTruth::shape`]: the simulator's block set (VPG's 8 shapes).
pub mod object_shape {
    /// Not a known shape (an empty slot, or a simulator newer than this contract).
    pub const UNKNOWN: u32 = 0;
    pub const CUBE: u32 = 1;
    pub const BRICK: u32 = 2;
    pub const PLANK: u32 = 3;
    pub const PILLAR: u32 = 4;
    pub const SLAB: u32 = 5;
    pub const CYLINDER: u32 = 6;
    pub const PRISM: u32 = 7;
    pub const HALF_DISC: u32 = 8;

    /// The scene-file name of a shape code ("unknown" for any other code).
    pub fn name(code: u32) -> &'static str {
        match code {
            CUBE => "cube",
            BRICK => "brick",
            PLANK => "plank",
            PILLAR => "pillar",
            SLAB => "slab",
            CYLINDER => "cylinder",
            PRISM => "prism",
            HALF_DISC => "half-disc",
            _ => "unknown",
        }
    }
}

/// Ground truth of one object: where it is, how it is turned and how big it is.
///
/// **Sim-only, for evaluation and the oracle ceiling only.** A real cell has no such answer:
/// no deployable policy (model, heuristic) may ever read it.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
pub struct ObjectTruth {
    /// Centre of the object's local bounding box, world frame (m).
    pub position_m: [f32; 3],
    /// Object-to-world rotation, unit quaternion (x, y, z, w).
    pub orientation_xyzw: [f32; 4],
    /// Half sizes (m) of the object's axis-aligned bounding box in its own frame, scale
    /// applied: the object is contained in the box ±`half_extents_m` about `position_m`,
    /// turned by `orientation_xyzw`.
    pub half_extents_m: [f32; 3],
    /// An [`object_shape`] code.
    pub shape: u32,
    pub _pad: u32,
}

/// The answer to a [`SimControlRequest`]: outcome and the scene's ground truth after it.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
pub struct SimControlResponse {
    pub request_id: u64,
    pub ok: u8,
    pub _pad: [u8; 3],
    pub objects_total: u32,
    pub objects_in_workspace: u32,
    pub objects_in_bin: u32,
    pub objects_elsewhere: u32,
    pub _pad2: u32,
    pub error: FixedText,
    /// Valid entries of `objects`: `min(objects_total, MAX_TRUTH_OBJECTS)`.
    ///
    /// **Sim-only, for evaluation and the oracle ceiling only**, like `objects`: never read
    /// by a deployable policy.
    pub object_count: u32,
    pub _pad3: u32,
    /// Every object's pose and size (the first `object_count`, in the simulator's order; the
    /// rest default). Filled in every answer, whatever the request kind.
    pub objects: [ObjectTruth; MAX_TRUTH_OBJECTS],
}

impl Default for SimControlResponse {
    fn default() -> Self {
        Self {
            request_id: 0,
            ok: 0,
            _pad: [0; 3],
            objects_total: 0,
            objects_in_workspace: 0,
            objects_in_bin: 0,
            objects_elsewhere: 0,
            _pad2: 0,
            error: FixedText::default(),
            object_count: 0,
            _pad3: 0,
            objects: [ObjectTruth::default(); MAX_TRUTH_OBJECTS],
        }
    }
}

impl SimControlResponse {
    /// The valid object entries (`object_count`, clamped to the array: a corrupt count reads
    /// no further).
    pub fn truth(&self) -> &[ObjectTruth] {
        let n = (self.object_count as usize).min(MAX_TRUTH_OBJECTS);
        &self.objects[..n]
    }
}

/// The processes of a deployment.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProcessKind {
    SimServer = 1,
    Perception = 2,
    Inference = 3,
    Controller = 4,
}

impl ProcessKind {
    pub const ALL: [ProcessKind; 4] = [
        ProcessKind::SimServer,
        ProcessKind::Perception,
        ProcessKind::Inference,
        ProcessKind::Controller,
    ];

    /// The process (and binary) name.
    pub fn name(self) -> &'static str {
        match self {
            ProcessKind::SimServer => "sim-server",
            ProcessKind::Perception => "perception",
            ProcessKind::Inference => "inference",
            ProcessKind::Controller => "controller",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| *k as u32 == code)
    }
}

/// Process life-cycle states in a [`Heartbeat`].
pub mod process_state {
    pub const STARTING: u32 = 1;
    pub const READY: u32 = 2;
    pub const STOPPING: u32 = 3;
}

/// Liveness and readiness of one process, published periodically (every process → supervisor).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct Heartbeat {
    /// A [`ProcessKind`] code.
    pub process: u32,
    pub pid: u32,
    /// Increases by one per beat.
    pub seq: u64,
    pub stamp_ns: u64,
    /// A [`process_state`] code.
    pub state: u32,
    pub _pad: u32,
    /// Messages handled since start (frames, heightmaps, proposals, ticks), for watching progress.
    pub handled: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good_header() -> FrameHeader {
        FrameHeader {
            fx: 450.0,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            camera_to_world: crate::conventions::look_at(
                [0.5, 0.0, 0.7],
                [0.5, 0.0, 0.0],
                [1.0, 0.0, 0.0],
            ),
            width: 640,
            height: 480,
            color_encoding: COLOR_ENCODING_RGB8,
            depth_encoding: DEPTH_ENCODING_F32_M,
            ..Default::default()
        }
    }

    #[test]
    fn frame_layout_aligns_depth() {
        let l = FrameLayout::new(641, 3);
        assert_eq!(l.depth_offset % 4, 0);
        assert!(l.depth_offset >= 641 * 3 * 3);
        assert_eq!(l.total_len, l.depth_offset + 641 * 3 * 4);
    }

    #[test]
    fn frame_header_accepts_good_and_names_bad_fields() {
        let h = good_header();
        let len = FrameLayout::new(640, 480).total_len;
        assert!(h.validate(len).is_ok());
        let err = h.validate(len - 1).unwrap_err().to_string();
        assert!(err.contains("payload length"), "{err}");
        let mut z = h;
        z.width = 0;
        assert!(z.validate(0).unwrap_err().to_string().contains("width"));
        let mut p = h;
        p.camera_to_world[5] = f64::NAN;
        assert!(p
            .validate(len)
            .unwrap_err()
            .to_string()
            .contains("camera_to_world"));
        let mut f = h;
        f.fx = -1.0;
        assert!(f.validate(len).unwrap_err().to_string().contains("fx"));
    }

    #[test]
    fn heightmap_header_checks_length() {
        let h = HeightmapHeader {
            rows: 224,
            cols: 224,
            cell_m: 0.002,
            ..Default::default()
        };
        let l = HeightmapLayout::new(224, 224);
        assert!(h.validate(l.total_len).is_ok());
        assert!(h.validate(l.total_len + 4).is_err());
    }

    #[test]
    fn fixed_text_round_trips_and_truncates_on_char_boundary() {
        assert_eq!(FixedText::new("scenes/a.toml").as_str(), "scenes/a.toml");
        let long = "é".repeat(200);
        let t = FixedText::new(&long);
        assert!(t.as_str().len() <= 252 && t.as_str().chars().all(|c| c == 'é'));
        let mut corrupt = FixedText::new("ab");
        corrupt.len = 9999;
        assert_eq!(corrupt.as_str().len(), 252.min(corrupt.bytes.len()));
    }

    #[test]
    fn sim_control_response_layout_is_explicit() {
        use std::mem::{align_of, offset_of, size_of};
        assert_eq!(size_of::<ObjectTruth>(), 48);
        assert_eq!(align_of::<ObjectTruth>(), 4);
        assert_eq!(offset_of!(ObjectTruth, orientation_xyzw), 12);
        assert_eq!(offset_of!(ObjectTruth, half_extents_m), 28);
        assert_eq!(offset_of!(ObjectTruth, shape), 40);
        // Every byte is a named field: no implicit padding anywhere.
        assert_eq!(offset_of!(SimControlResponse, error), 32);
        assert_eq!(offset_of!(SimControlResponse, object_count), 32 + 256);
        assert_eq!(offset_of!(SimControlResponse, objects), 32 + 256 + 8);
        assert_eq!(
            size_of::<SimControlResponse>(),
            32 + 256 + 8 + MAX_TRUTH_OBJECTS * 48
        );
        assert_eq!(
            size_of::<SimControlResponse>() % align_of::<SimControlResponse>(),
            0
        );
    }

    #[test]
    fn sim_control_response_default_and_truth_slice() {
        let mut r = SimControlResponse::default();
        assert_eq!((r.ok, r.object_count), (0, 0));
        assert!(r.truth().is_empty());
        assert!(r.objects.iter().all(|o| *o == ObjectTruth::default()));
        r.object_count = 2;
        r.objects[1].shape = object_shape::BRICK;
        assert_eq!(r.truth().len(), 2);
        assert_eq!(object_shape::name(r.truth()[1].shape), "brick");
        r.object_count = 9999;
        assert_eq!(r.truth().len(), MAX_TRUTH_OBJECTS);
        assert_eq!(object_shape::name(99), "unknown");
    }

    #[test]
    fn process_kind_names_round_trip() {
        for k in ProcessKind::ALL {
            assert_eq!(ProcessKind::from_name(k.name()), Some(k));
            assert_eq!(ProcessKind::from_code(k as u32), Some(k));
        }
        assert_eq!(ProcessKind::from_name("nope"), None);
    }
}
