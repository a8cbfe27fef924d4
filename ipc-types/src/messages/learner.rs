//! The learner edge: transitions (controller → learner) and acknowledgements back.

use iceoryx2::prelude::ZeroCopySend;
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
