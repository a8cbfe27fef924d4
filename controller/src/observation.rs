//! What one camera trigger gives the robot program: the depth heightmap and the proposal
//! (with its Q-maps) that answer it.

use ipc_types::messages::{Action, ProposalHeader, StageStamps};
use ipc_types::WorkspaceBounds;

/// A depth heightmap (m above the table, row-major, row 0 at y_min).
#[derive(Debug, Clone, PartialEq)]
pub struct Heightmap {
    pub rows: usize,
    pub cols: usize,
    pub cell_m: f64,
    pub workspace: WorkspaceBounds,
    pub depth: Vec<f32>,
}

impl Heightmap {
    pub fn at(&self, row: usize, col: usize) -> f32 {
        self.depth[row * self.cols + col]
    }

    /// An empty table over the default workspace (224 × 224 cells of 2 mm).
    pub fn empty_default() -> Self {
        Self {
            rows: 224,
            cols: 224,
            cell_m: 0.002,
            workspace: WorkspaceBounds::DEFAULT,
            depth: vec![0.0; 224 * 224],
        }
    }
}

/// One observation: the heightmap and proposal answering one camera trigger.
#[derive(Debug, Clone)]
pub struct Observation {
    pub trigger_id: u64,
    pub frame_id: u64,
    pub heightmap: Heightmap,
    pub proposal: ProposalHeader,
    /// `num_primitives × num_rotations × rows × cols` Q values (may be empty when the
    /// proposer sent none).
    pub qmaps: Vec<f32>,
    /// Stage stamps with `proposal_received_ns` set.
    pub stamps: StageStamps,
}

impl Observation {
    /// Q of the proposal's maps at an action; NaN where there are no maps or it is outside.
    pub fn q_of(&self, a: &Action) -> f32 {
        let hm = &self.heightmap;
        let rotations = self.proposal.num_rotations.max(1);
        if a.row as usize >= hm.rows || a.col as usize >= hm.cols || a.rotation_index >= rotations {
            return f32::NAN;
        }
        let map = (a.primitive * rotations + a.rotation_index) as usize;
        let idx = (map * hm.rows + a.row as usize) * hm.cols + a.col as usize;
        self.qmaps.get(idx).copied().unwrap_or(f32::NAN)
    }

    /// Q-map channels the proposal carries (1: grasp only; 3: grasp, push, push back).
    pub fn num_primitives(&self) -> u32 {
        self.proposal.primitives() as u32
    }
}

#[cfg(test)]
impl Heightmap {
    /// The default workspace with square blocks `h` high and `2·half + 1` cells wide, one
    /// centred on each (row, col).
    pub(crate) fn with_blocks(blocks: &[(usize, usize)], half: usize, h: f32) -> Self {
        let mut hm = Self::empty_default();
        for &(row, col) in blocks {
            for r in row - half..=row + half {
                for c in col - half..=col + half {
                    hm.depth[r * hm.cols + c] = h;
                }
            }
        }
        hm
    }
}

#[cfg(test)]
impl Observation {
    /// Frame `frame` of a fake camera: the heightmap and a proposal at (row, col) over 16
    /// rotations of 180° with Q and max Q `q`, without Q-maps.
    pub(crate) fn fake(frame: u64, heightmap: Heightmap, row: usize, col: usize, q: f32) -> Self {
        Self {
            trigger_id: frame,
            frame_id: frame,
            heightmap,
            proposal: ProposalHeader {
                row: row as u32,
                col: col as u32,
                num_rotations: 16,
                rotation_span_deg: 180.0,
                q,
                max_q: q,
                ..Default::default()
            },
            qmaps: vec![],
            stamps: StageStamps::default(),
        }
    }
}
