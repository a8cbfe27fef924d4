//! Baseline policies beside the learned one: a uniformly random action and a fixed
//! geometric heuristic. Both see only the depth heightmap, as the model does.

use rand::Rng;

use ipc_types::messages::Action;
use ipc_types::yaw_to_rotation;

use crate::episode::Heightmap;

/// Cells above this height (m) belong to an object blob.
pub const BLOB_HEIGHT_M: f32 = 0.01;
/// Cells within this much (m) of a blob's highest cell count as its top.
pub const TOP_TOLERANCE_M: f32 = 0.005;

fn action(rotation_index: u32, row: usize, col: usize) -> Action {
    Action {
        rotation_index,
        row: row as u32,
        col: col as u32,
        _pad: 0,
    }
}

/// A uniformly random cell of the heightmap (every cell lies in the workspace) and rotation.
pub fn random_action(hm: &Heightmap, num_rotations: u32, rng: &mut impl Rng) -> Action {
    let row = rng.random_range(0..hm.rows.max(1));
    let col = rng.random_range(0..hm.cols.max(1));
    action(rng.random_range(0..num_rotations.max(1)), row, col)
}

/// One connected blob of cells above [`BLOB_HEIGHT_M`] (8-connected).
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Cell indices (row · cols + col).
    pub cells: Vec<usize>,
}

/// The 8-connected blobs of cells above [`BLOB_HEIGHT_M`], largest first.
pub fn blobs(hm: &Heightmap) -> Vec<Blob> {
    let (rows, cols) = (hm.rows, hm.cols);
    let n = rows * cols;
    if hm.depth.len() < n {
        return Vec::new();
    }
    let solid = |i: usize| hm.depth[i].is_finite() && hm.depth[i] > BLOB_HEIGHT_M;
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..n {
        if seen[start] || !solid(start) {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut cells = Vec::new();
        while let Some(i) = stack.pop() {
            cells.push(i);
            let (r, c) = ((i / cols) as isize, (i % cols) as isize);
            for dr in -1..=1 {
                for dc in -1..=1 {
                    let (nr, nc) = (r + dr, c + dc);
                    if nr < 0 || nc < 0 || nr >= rows as isize || nc >= cols as isize {
                        continue;
                    }
                    let j = nr as usize * cols + nc as usize;
                    if !seen[j] && solid(j) {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out.push(Blob { cells });
    }
    // Largest first; ties keep scan order (stable sort), so the choice is deterministic.
    out.sort_by_key(|b| std::cmp::Reverse(b.cells.len()));
    out
}

/// Direction (rad, in the world x–y plane) of a blob's minor principal axis.
///
/// Columns run along world +x and rows along world +y, so an angle between cell offsets is
/// the same angle in the world.
pub fn minor_axis_yaw(hm: &Heightmap, cells: &[usize]) -> f64 {
    let n = cells.len().max(1) as f64;
    let coords = cells
        .iter()
        .map(|i| ((i % hm.cols) as f64, (i / hm.cols) as f64));
    let (sx, sy) = coords
        .clone()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
    for (x, y) in coords {
        let (dx, dy) = (x - mx, y - my);
        cxx += dx * dx;
        cyy += dy * dy;
        cxy += dx * dy;
    }
    // Major axis angle of the 2 × 2 covariance; the minor one is perpendicular to it.
    let major = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
    major + std::f64::consts::FRAC_PI_2
}

/// The heuristic grasp and the world yaw it closes along.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeuristicGrasp {
    pub action: Action,
    pub yaw_rad: f64,
}

/// The fixed baseline (not tuned against the model): the highest point of the largest
/// 8-connected blob of cells above 1 cm, with the fingers closing across the blob's minor
/// principal axis. A flat top has many equally high cells: among the cells within
/// [`TOP_TOLERANCE_M`] of the highest, the one nearest their centroid is taken. `None` when no
/// cell stands above 1 cm.
pub fn heuristic_action(
    hm: &Heightmap,
    num_rotations: u32,
    span_deg: f64,
) -> Option<HeuristicGrasp> {
    let blob = blobs(hm).into_iter().next()?;
    let top = blob
        .cells
        .iter()
        .map(|i| hm.depth[*i])
        .fold(f32::NEG_INFINITY, f32::max);
    let tops: Vec<usize> = blob
        .cells
        .iter()
        .copied()
        .filter(|i| hm.depth[*i] >= top - TOP_TOLERANCE_M)
        .collect();
    let n = tops.len() as f64;
    let (cr, cc) = tops.iter().fold((0.0, 0.0), |(r, c), i| {
        (r + (i / hm.cols) as f64 / n, c + (i % hm.cols) as f64 / n)
    });
    let best = tops.iter().copied().min_by(|a, b| {
        let d = |i: usize| {
            let (r, c) = ((i / hm.cols) as f64, (i % hm.cols) as f64);
            (r - cr).powi(2) + (c - cc).powi(2)
        };
        d(*a).total_cmp(&d(*b))
    })?;
    let yaw = minor_axis_yaw(hm, &blob.cells);
    let rot = yaw_to_rotation(yaw, num_rotations.max(1) as usize, span_deg) as u32;
    Some(HeuristicGrasp {
        action: action(rot, best / hm.cols, best % hm.cols),
        yaw_rad: yaw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{closing_axis, rotation_to_yaw, WorkspaceBounds};
    use rand::SeedableRng;

    fn empty() -> Heightmap {
        Heightmap {
            rows: 224,
            cols: 224,
            cell_m: 0.002,
            workspace: WorkspaceBounds::DEFAULT,
            depth: vec![0.0; 224 * 224],
        }
    }

    fn fill(
        hm: &mut Heightmap,
        rows: std::ops::Range<usize>,
        cols: std::ops::Range<usize>,
        h: f32,
    ) {
        for r in rows {
            for c in cols.clone() {
                hm.depth[r * hm.cols + c] = h;
            }
        }
    }

    /// The closing direction of a rotation, as a unit vector in the world.
    fn closing(rot: u32) -> (f64, f64) {
        closing_axis(rotation_to_yaw(rot as usize, 16, 180.0))
    }

    #[test]
    fn a_bar_along_x_is_closed_along_y() {
        let mut hm = empty();
        fill(&mut hm, 100..112, 60..160, 0.03); // 20 cm along x, 2.4 cm along y
        let g = heuristic_action(&hm, 16, 180.0).unwrap();
        assert_eq!(g.action.rotation_index, 8, "90° of 180° in 16 steps");
        let (x, y) = closing(g.action.rotation_index);
        assert!(x.abs() < 1e-9 && (y.abs() - 1.0).abs() < 1e-9);
        // The centre of the flat top.
        assert!((105..=106).contains(&g.action.row), "{:?}", g.action);
        assert!((109..=110).contains(&g.action.col), "{:?}", g.action);
    }

    #[test]
    fn a_bar_along_y_is_closed_along_x() {
        let mut hm = empty();
        fill(&mut hm, 40..180, 100..115, 0.05);
        let g = heuristic_action(&hm, 16, 180.0).unwrap();
        assert_eq!(g.action.rotation_index, 0);
        let (x, _) = closing(0);
        assert!((x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_diagonal_bar_is_closed_across_it() {
        let mut hm = empty();
        // Cells along the +45° diagonal (x and y growing together), 5 cells thick.
        for k in 40..160usize {
            for t in 0..5usize {
                hm.depth[(k + t) * 224 + k] = 0.03;
            }
        }
        let g = heuristic_action(&hm, 16, 180.0).unwrap();
        // The minor axis is at 135° (mod 180°): rotation 12 of 16.
        assert_eq!(g.action.rotation_index, 12, "{g:?}");
        let (x, y) = closing(12);
        assert!((x * 1.0 + y * 1.0).abs() < 1e-9, "perpendicular to the bar");
    }

    #[test]
    fn the_largest_blob_wins_and_its_highest_point_is_taken() {
        let mut hm = empty();
        fill(&mut hm, 20..40, 20..40, 0.08); // 400 cells, tall
        fill(&mut hm, 120..160, 120..160, 0.025); // 1600 cells
        fill(&mut hm, 150..156, 130..136, 0.05); // a block standing on the big one
        let g = heuristic_action(&hm, 16, 180.0).unwrap();
        assert!((150..156).contains(&(g.action.row as usize)), "{g:?}");
        assert!((130..136).contains(&(g.action.col as usize)), "{g:?}");
    }

    #[test]
    fn blobs_are_eight_connected_and_ignore_low_cells() {
        let mut hm = empty();
        fill(&mut hm, 10..20, 10..20, 0.03);
        fill(&mut hm, 20..30, 20..30, 0.03); // touches the first only at a corner
        fill(&mut hm, 100..200, 100..200, 0.009); // below 1 cm: table noise
        let b = blobs(&hm);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].cells.len(), 200);
        assert!(heuristic_action(&empty(), 16, 180.0).is_none());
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
