//! The proposal edge (inference → controller): the best grasp and the Q-maps behind it.

use iceoryx2::prelude::ZeroCopySend;

use super::StageStamps;
/// Header of a proposal; the payload is the Q-maps as f32 bytes,
/// `num_primitives × num_rotations × rows × cols` (primitive-major: channel
/// [`super::primitive`] `p` first), each map in the unrotated heightmap frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct ProposalHeader {
    pub source_frame_id: u64,
    pub trigger_id: u64,
    pub stamps: StageStamps,
    /// Best action: primitive, rotation index, heightmap row and column.
    pub primitive: u32,
    /// Q-map channels in the payload: 1 (grasp only) or [`super::primitive::WITH_PUSH`];
    /// 0 reads as 1.
    pub num_primitives: u32,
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
        self.primitives()
            * self.num_rotations as usize
            * self.rows as usize
            * self.cols as usize
            * 4
    }

    /// Q-map channels (at least 1).
    pub fn primitives(&self) -> usize {
        self.num_primitives.max(1) as usize
    }
}
