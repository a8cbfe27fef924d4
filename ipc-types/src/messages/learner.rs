//! The learner edge: transitions (controller → learner) and acknowledgements back.

use iceoryx2::prelude::ZeroCopySend;
/// An action in heightmap terms: a primitive ([`primitive`]) at a rotation and a cell.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct Action {
    pub rotation_index: u32,
    pub row: u32,
    pub col: u32,
    /// [`primitive::GRASP`] (0, what every grasp-only agent sends), [`primitive::PUSH`] or
    /// [`primitive::PUSH_BACK`].
    pub primitive: u32,
}

impl Action {
    pub fn is_push(&self) -> bool {
        primitive::is_push(self.primitive)
    }
}

/// The motion primitives an action can name. A primitive is also the index of its Q-map
/// channel in a proposal: a grasp-only model sends one channel, a push-and-grasp model three.
pub mod primitive {
    /// Grasp at the cell, the fingers' closing axis at the rotation's yaw.
    pub const GRASP: u32 = 0;
    /// Push from the cell with the closed gripper along the rotation's yaw.
    pub const PUSH: u32 = 1;
    /// Push from the cell along the rotation's yaw + π (a 180° rotation span covers every
    /// push direction with the two).
    pub const PUSH_BACK: u32 = 2;
    /// Channels of a push-and-grasp model.
    pub const WITH_PUSH: u32 = 3;

    pub fn is_push(p: u32) -> bool {
        p == PUSH || p == PUSH_BACK
    }

    /// The direction (rad, world yaw) a push of this primitive moves at gripper yaw `yaw_rad`.
    pub fn push_direction_rad(p: u32, yaw_rad: f64) -> f64 {
        if p == PUSH_BACK {
            yaw_rad + std::f64::consts::PI
        } else {
            yaw_rad
        }
    }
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
    /// A push after which the heightmap's occupied area shrank by more than
    /// `controller.push_loss_cells`: objects pushed out of the camera's view or onto each
    /// other, judged from the two heightmaps alone.
    pub const AREA_LOST: u32 = 1 << 9;
    /// A grasp whose open fingers would have landed on something in the heightmap: its
    /// descent stopped above it (`controller.finger_clearance_m`).
    pub const FINGERS_RAISED: u32 = 1 << 10;
    /// A guarded motion felt a contact above `controller.guard_force_n` and stopped there: a
    /// grasp closed where its fingers stopped, a push rose.
    pub const FORCE_STOPPED: u32 = 1 << 11;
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
