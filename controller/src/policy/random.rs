//! The uniformly random baseline.

use rand::rngs::StdRng;
use rand::Rng;

use ipc_types::messages::Action;

use super::{Context, Decision, Policy};
use crate::observation::Heightmap;

/// A uniformly random cell of the heightmap (every cell lies in the workspace) and rotation.
pub fn random_action(hm: &Heightmap, num_rotations: u32, rng: &mut impl Rng) -> Action {
    Action {
        rotation_index: rng.random_range(0..num_rotations.max(1)),
        row: rng.random_range(0..hm.rows.max(1)) as u32,
        col: rng.random_range(0..hm.cols.max(1)) as u32,
        primitive: 0,
    }
}

pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn choose(&mut self, ctx: &Context, rng: &mut StdRng) -> Decision {
        Decision::baseline(
            ctx.obs,
            random_action(&ctx.obs.heightmap, ctx.num_rotations, rng),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn empty() -> Heightmap {
        Heightmap::empty_default()
    }

    #[test]
    fn random_actions_cover_the_heightmap_and_every_rotation() {
        let hm = empty();
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let mut rots = [0u32; 16];
        let (mut min_r, mut max_r, mut min_c, mut max_c) = (u32::MAX, 0, u32::MAX, 0);
        for _ in 0..4000 {
            let a = random_action(&hm, 16, &mut rng);
            assert!(a.row < 224 && a.col < 224 && a.rotation_index < 16);
            rots[a.rotation_index as usize] += 1;
            min_r = min_r.min(a.row);
            max_r = max_r.max(a.row);
            min_c = min_c.min(a.col);
            max_c = max_c.max(a.col);
        }
        // Uniform: every rotation near 250 of 4000, the cells reach every edge.
        assert!(rots.iter().all(|n| (170..330).contains(n)), "{rots:?}");
        assert!(min_r < 5 && max_r > 218 && min_c < 5 && max_c > 218);
    }
}
