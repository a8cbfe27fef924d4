//! Scripted world poses (x, y, yaw), executed in order exactly (tests, demos).

use rand::rngs::StdRng;

use ipc_types::messages::Action;
use ipc_types::{world_to_pixel, yaw_to_rotation};

use super::{Context, Decision, Policy};

pub struct ScriptedPolicy {
    actions: Vec<[f64; 3]>,
    /// The primitive of each action (grasp past the end).
    primitives: Vec<u32>,
    next: usize,
}

impl ScriptedPolicy {
    pub fn new(actions: Vec<[f64; 3]>, primitives: Vec<u32>) -> Self {
        Self {
            actions,
            primitives,
            next: 0,
        }
    }
}

impl Policy for ScriptedPolicy {
    fn choose(&mut self, ctx: &Context, _rng: &mut StdRng) -> Decision {
        let t = self
            .actions
            .get(self.next)
            .copied()
            .unwrap_or([f64::NAN; 3]);
        let primitive = self.primitives.get(self.next).copied().unwrap_or(0);
        self.next += 1;
        let hm = &ctx.obs.heightmap;
        let (row, col) = world_to_pixel(&hm.workspace, hm.cell_m, t[0], t[1]).unwrap_or((0, 0));
        let rotation_index = if t[2].is_finite() {
            yaw_to_rotation(t[2], ctx.num_rotations.max(1) as usize, ctx.span_deg) as u32
        } else {
            0
        };
        let action = Action {
            rotation_index,
            row: row as u32,
            col: col as u32,
            primitive,
        };
        // A push starts at its cell and goes along its rotation's yaw (the push path takes
        // its height from the heightmap there); a grasp takes the exact world target.
        Decision {
            world_target: (!action.is_push()).then_some(t),
            ..Decision::baseline(ctx.obs, action)
        }
    }

    fn finished(&self) -> bool {
        self.next >= self.actions.len()
    }

    fn honours_exclusions(&self) -> bool {
        false
    }
}
