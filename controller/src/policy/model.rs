//! The learned policy: ε-greedy over the proposal's Q-maps, of every primitive they carry
//! (grasp; with a push head also push and push back).

use rand::rngs::StdRng;
use rand::Rng;

use ipc_types::messages::{primitive, Action};

use super::reachable::GraspReach;
use super::{is_excluded, Context, Decision, Exclusion, Policy};
use crate::observation::Observation;

pub struct ModelPolicy {
    /// Greedy grasps must reach deep enough between what stands under the fingers
    /// (`controller.reachable_grasps_only`); `None`: every grasp may be chosen.
    pub reach: Option<GraspReach>,
    /// Greedy choices judge each pixel by its maps' mean over ± this many cells
    /// (`controller.greedy_q_smoothing_m`, [`super::robust`]); 0: by its own Q.
    pub smoothing_cells: usize,
}

impl Policy for ModelPolicy {
    fn choose(&mut self, ctx: &Context, rng: &mut StdRng) -> Decision {
        if ctx.epsilon > 0.0 && rng.random_bool(ctx.epsilon.clamp(0.0, 1.0)) {
            return explore(ctx.obs, rng);
        }
        let allowed = |a: &Action| self.reach.as_ref().is_none_or(|r| r.reaches(ctx.obs, a));
        if self.smoothing_cells > 0 {
            if let Some(d) = greedy_smoothed(ctx.obs, ctx.excluded, self.smoothing_cells, allowed) {
                return d;
            }
        }
        greedy_where(ctx.obs, ctx.excluded, allowed)
    }
}

/// The best action of the maps averaged over ± `radius_cells` around each pixel
/// ([`super::robust::box_mean_maps`]) among those not excluded and `allowed`; scored by its
/// own Q. `None` when the proposal carries no maps or nothing is left.
pub fn greedy_smoothed(
    obs: &Observation,
    excluded: &[Exclusion],
    radius_cells: usize,
    allowed: impl Fn(&Action) -> bool,
) -> Option<Decision> {
    let hm = &obs.heightmap;
    let smoothed = super::robust::box_mean_maps(&obs.qmaps, hm.rows, hm.cols, radius_cells);
    let rotations = obs.proposal.num_rotations.max(1);
    best_outside(obs, &smoothed, excluded, rotations, &allowed)
        .map(|action| Decision::baseline(obs, action))
}

/// The proposal's best action, or — when it is excluded — the best of the Q-maps outside the
/// exclusions (the proposal again when there are no maps or nothing else is left).
pub fn greedy(obs: &Observation, excluded: &[Exclusion]) -> Decision {
    greedy_where(obs, excluded, |_| true)
}

/// [`greedy`] over the actions `allowed` accepts (the proposal again when none is left).
pub fn greedy_where(
    obs: &Observation,
    excluded: &[Exclusion],
    allowed: impl Fn(&Action) -> bool,
) -> Decision {
    let p = &obs.proposal;
    let best = Action {
        rotation_index: p.rotation_index,
        row: p.row,
        col: p.col,
        primitive: p.primitive,
    };
    let rotations = p.num_rotations.max(1);
    let action = if is_excluded(&best, excluded, rotations) || !allowed(&best) {
        best_outside(obs, &obs.qmaps, excluded, rotations, &allowed).unwrap_or(best)
    } else {
        best
    };
    Decision {
        predicted_q: if action == best {
            p.q
        } else {
            obs.q_of(&action)
        },
        ..Decision::baseline(obs, action)
    }
}

/// The action of the highest finite value of `values` (the maps, or maps derived from them,
/// laid out as `obs.qmaps`) that is not excluded and is `allowed`.
fn best_outside(
    obs: &Observation,
    values: &[f32],
    excluded: &[Exclusion],
    rotations: u32,
    allowed: &impl Fn(&Action) -> bool,
) -> Option<Action> {
    let hm = &obs.heightmap;
    let n = hm.rows * hm.cols;
    let per_primitive = rotations as usize * n;
    if n == 0 || values.len() != obs.num_primitives() as usize * per_primitive {
        return None;
    }
    let mut best: Option<(f32, Action)> = None;
    for (i, &q) in values.iter().enumerate() {
        if !q.is_finite() || best.is_some_and(|(b, _)| q <= b) {
            continue;
        }
        let k = i % per_primitive;
        let a = Action {
            rotation_index: (k / n) as u32,
            row: ((k % n) / hm.cols) as u32,
            col: (k % hm.cols) as u32,
            primitive: (i / per_primitive) as u32,
        };
        if !is_excluded(&a, excluded, rotations) && allowed(&a) {
            best = Some((q, a));
        }
    }
    best.map(|(_, a)| a)
}

/// How far behind a random object cell an exploring push starts (m): beside the object, so
/// that the push runs into it (a push started on top of an object passes over it).
pub const EXPLORE_PUSH_SETBACK_M: f64 = 0.04;

/// Exploration: a random rotation and a random cell among those above 1 cm (any cell when
/// none is). With push maps, half the explorations are pushes (VPG), in either direction,
/// started [`EXPLORE_PUSH_SETBACK_M`] behind the object cell.
pub fn explore(obs: &Observation, rng: &mut StdRng) -> Decision {
    let hm = &obs.heightmap;
    let objects: Vec<usize> = (0..hm.depth.len())
        .filter(|i| hm.depth[*i] > 0.01)
        .collect();
    let cell = if objects.is_empty() {
        rng.random_range(0..hm.depth.len().max(1))
    } else {
        objects[rng.random_range(0..objects.len())]
    };
    let rotations = obs.proposal.num_rotations.max(1);
    let rotation_index = rng.random_range(0..rotations);
    let cols = hm.cols.max(1);
    let (mut row, mut col) = ((cell / cols) as u32, (cell % cols) as u32);
    let prim = if obs.num_primitives() >= primitive::WITH_PUSH && rng.random_bool(0.5) {
        let p = if rng.random_bool(0.5) {
            primitive::PUSH
        } else {
            primitive::PUSH_BACK
        };
        let yaw = ipc_types::rotation_to_yaw(
            rotation_index as usize,
            rotations as usize,
            obs.proposal.rotation_span_deg,
        );
        let d = primitive::push_direction_rad(p, yaw);
        // Columns are x and rows y (DESIGN.md): step back against the push direction.
        let back = EXPLORE_PUSH_SETBACK_M / hm.cell_m;
        let r = (row as f64 - back * d.sin()).round();
        let c = (col as f64 - back * d.cos()).round();
        row = r.clamp(0.0, hm.rows.saturating_sub(1) as f64) as u32;
        col = c.clamp(0.0, hm.cols.saturating_sub(1) as f64) as u32;
        p
    } else {
        primitive::GRASP
    };
    let action = Action {
        rotation_index,
        row,
        col,
        primitive: prim,
    };
    Decision {
        explored: true,
        ..Decision::baseline(obs, action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observation::Heightmap;
    use ipc_types::messages::{ProposalHeader, StageStamps};
    use ipc_types::WorkspaceBounds;

    fn obs() -> Observation {
        let (rows, cols) = (20, 20);
        let mut qmaps = vec![0.1f32; 2 * rows * cols];
        qmaps[(rows + 5) * cols + 5] = 0.9; // rotation 1, (5, 5): the proposal
        qmaps[15 * cols + 15] = 0.8; // rotation 0, (15, 15): second best
        qmaps[(rows + 6) * cols + 5] = 0.85; // next to the proposal
        Observation {
            trigger_id: 1,
            frame_id: 1,
            heightmap: Heightmap {
                rows,
                cols,
                cell_m: 0.002,
                workspace: WorkspaceBounds::DEFAULT,
                depth: vec![0.0; rows * cols],
            },
            proposal: ProposalHeader {
                rotation_index: 1,
                row: 5,
                col: 5,
                num_rotations: 2,
                q: 0.9,
                max_q: 0.9,
                ..Default::default()
            },
            qmaps,
            stamps: StageStamps::default(),
        }
    }

    #[test]
    fn greedy_takes_the_proposal_unless_it_just_failed_then_the_next_best_elsewhere() {
        let o = obs();
        let d = greedy(&o, &[]);
        assert_eq!((d.action.row, d.action.col, d.predicted_q), (5, 5, 0.9));
        let failed = d.action;
        let d = greedy(&o, &[Exclusion::failed(failed)]);
        assert_eq!(
            (d.action.rotation_index, d.action.row, d.action.col),
            (0, 15, 15),
            "the neighbour at 0.85 is excluded with the failed action"
        );
        assert_eq!(d.predicted_q, 0.8);
        assert!(!d.explored);
    }
}
