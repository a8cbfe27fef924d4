//! Packed arrangements, VPG's adversarial cases: 2–4 clusters of 3–6 cuboid blocks (cube,
//! slab, pillar, brick, plank) lying flat and pressed together side by side in tight rows
//! ([`ROW_GAP_M`] apart, long sides across the row, like books on a shelf), each cluster at a
//! random position and yaw, at least [`CLUSTER_CLEARANCE_M`] from the others and inside the
//! workspace with an [`EDGE_MARGIN_M`] margin. A grasp finds no room for the fingers between
//! blocks. The packed suite (`qpick sim generate-suite --kind packed`) writes them as scene
//! files; a random reset lays one out when `sim.packed_reset_fraction` asks for it.

use std::ops::RangeInclusive;

use ipc_types::WorkspaceBounds;
use rand::rngs::StdRng;
use rand::Rng;

use crate::objects::{ShapeKind, COLORS};
use crate::scene::SceneObject;

/// Gap between neighbouring blocks of a row, and between rows (m): touching, not
/// interpenetrating.
pub const ROW_GAP_M: f64 = 0.0003;
/// Least gap between two clusters (m).
pub const CLUSTER_CLEARANCE_M: f64 = 0.02;
/// How far every block stays inside the workspace edge (m).
pub const EDGE_MARGIN_M: f64 = 0.02;
/// Clusters of a layout, and blocks per cluster.
pub const CLUSTERS: RangeInclusive<usize> = 2..=4;
pub const CLUSTER_BLOCKS: RangeInclusive<usize> = 3..=6;
/// Cluster-size draws before a block count is given up as out of reach.
const SIZE_DRAWS: usize = 10_000;
/// Positions tried for each cluster before the layout is given up.
const PLACEMENT_TRIES: usize = 500;
/// The cuboids of a row: 5 × 5 cm footprints, or 10 × 5 cm (one family per row, so that a
/// row is a straight strip and rows lie flush against each other).
const SQUARE: [ShapeKind; 3] = [ShapeKind::Cube, ShapeKind::Slab, ShapeKind::Pillar];
const LONG: [ShapeKind; 2] = [ShapeKind::Brick, ShapeKind::Plank];

/// One cluster of `m` blocks in its own frame (centred on its blocks' mean): 1 to 3 rows (at
/// most `m / 2`) along u, each row one footprint family with every block's long side across
/// the row (along v), blocks [`ROW_GAP_M`] apart; each row after the first flush against the
/// one before, staggered along u by up to half a block.
pub fn cluster(m: usize, rng: &mut StdRng) -> Vec<SceneObject> {
    let rows = rng.random_range(1..=(m / 2).clamp(1, 3));
    let cols = m.div_ceil(rows);
    let mut blocks: Vec<SceneObject> = Vec::new();
    let (mut v, mut previous_width) = (0.0, 0.0);
    for r in 0..rows {
        let in_row = cols.min(m - r * cols);
        let family: &[ShapeKind] = if rng.random_bool(0.5) { &LONG } else { &SQUARE };
        let [width, step, _] = family[0].size_m();
        let mut stagger = 0.0;
        if r > 0 {
            v += previous_width / 2.0 + ROW_GAP_M + width / 2.0;
            stagger = rng.random_range(-0.5..0.5) * step;
        }
        for c in 0..in_row {
            let shape = family[rng.random_range(0..family.len())];
            let color = COLORS[rng.random_range(0..COLORS.len())];
            let u = stagger + c as f64 * (step + ROW_GAP_M);
            blocks.push(SceneObject::lying_flat(
                shape,
                color,
                u,
                v,
                std::f64::consts::FRAC_PI_2,
            ));
        }
        previous_width = width;
    }
    let n = blocks.len() as f64;
    let mu = blocks.iter().map(|b| b.position_m[0]).sum::<f64>() / n;
    let mv = blocks.iter().map(|b| b.position_m[1]).sum::<f64>() / n;
    for b in &mut blocks {
        b.position_m[0] -= mu;
        b.position_m[1] -= mv;
    }
    blocks
}

/// `cluster` (in its own frame) turned by `yaw` and moved to (x, y).
pub fn place_cluster(cluster: &[SceneObject], x: f64, y: f64, yaw: f64) -> Vec<SceneObject> {
    let (s, c) = yaw.sin_cos();
    cluster
        .iter()
        .map(|b| {
            let [u, v, z] = b.position_m;
            let mut o = b.clone();
            o.position_m = [x + c * u - s * v, y + s * u + c * v, z];
            o.orientation_rpy[2] = (b.orientation_rpy[2] + yaw).rem_euclid(std::f64::consts::TAU);
            o
        })
        .collect()
}

/// Whether the whole footprint of a block lying flat is at least `margin` inside `ws`.
pub fn footprint_inside(ws: &WorkspaceBounds, o: &SceneObject, margin: f64) -> bool {
    let [sx, sy, _] = o.shape.size_m().map(|v| v * o.scale / 2.0);
    let (s, c) = o.orientation_rpy[2].sin_cos();
    let (ex, ey) = (
        (c * sx).abs() + (s * sy).abs(),
        (s * sx).abs() + (c * sy).abs(),
    );
    let [x, y, _] = o.position_m;
    x - ex >= ws.x_min_m + margin
        && x + ex <= ws.x_max_m - margin
        && y - ey >= ws.y_min_m + margin
        && y + ey <= ws.y_max_m - margin
}

/// A packed layout of `blocks` (a count in that range) inside `ws`: cluster sizes drawn until
/// they sum into the range, each cluster built by [`cluster`] and dropped at a random position
/// and yaw until it fits (inside the workspace, clear of the clusters already there). `None`
/// when no cluster sizes sum into the range or a cluster found no room.
pub fn layout(
    ws: &WorkspaceBounds,
    blocks: RangeInclusive<usize>,
    rng: &mut StdRng,
) -> Option<Vec<SceneObject>> {
    let sizes = (0..SIZE_DRAWS).find_map(|_| {
        let clusters = rng.random_range(CLUSTERS);
        let sizes: Vec<usize> = (0..clusters)
            .map(|_| rng.random_range(CLUSTER_BLOCKS))
            .collect();
        blocks
            .contains(&sizes.iter().sum::<usize>())
            .then_some(sizes)
    })?;
    let mut objects: Vec<SceneObject> = Vec::new();
    for m in sizes {
        let cluster = cluster(m, rng);
        let placed = (0..PLACEMENT_TRIES).find_map(|_| {
            let x = rng.random_range(ws.x_min_m..ws.x_max_m);
            let y = rng.random_range(ws.y_min_m..ws.y_max_m);
            let yaw = rng.random_range(0.0..std::f64::consts::TAU);
            let c = place_cluster(&cluster, x, y, yaw);
            let fits = c.iter().all(|b| footprint_inside(ws, b, EDGE_MARGIN_M))
                && c.iter().all(|b| {
                    objects
                        .iter()
                        .all(|o| o.clearance(b) >= CLUSTER_CLEARANCE_M)
                });
            fits.then_some(c)
        })?;
        objects.extend(placed);
    }
    Some(objects)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::config::Config;
    use rand::SeedableRng;

    #[test]
    fn layouts_of_ten_blocks_have_ten_inside_the_workspace_and_most_draws_find_one() {
        let ws = Config::default().workspace.bounds;
        let mut rng = StdRng::seed_from_u64(3);
        let layouts: Vec<_> = (0..20)
            .filter_map(|_| layout(&ws, 10..=10, &mut rng))
            .collect();
        assert!(
            layouts.len() >= 10,
            "{} of 20 draws found room",
            layouts.len()
        );
        for l in &layouts {
            assert_eq!(l.len(), 10);
            assert!(l.iter().all(|b| footprint_inside(&ws, b, EDGE_MARGIN_M)));
        }
        // Fewer blocks than the smallest two clusters hold: no layout, not a hang.
        assert!(layout(&ws, 2..=2, &mut rng).is_none());
    }
}
