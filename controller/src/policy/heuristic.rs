//! The geometric heuristic baseline: it sees only the depth heightmap, as the model does.

use ipc_types::messages::Action;
use ipc_types::{pixel_to_world, rotation_to_yaw, yaw_to_rotation};

use super::{is_excluded, Context, Decision, Exclusion, Policy};
use crate::finger_clearance::OpenFingers;
use crate::observation::Heightmap;

/// Cells above this height (m) belong to an object blob.
pub const BLOB_HEIGHT_M: f32 = 0.01;
/// Cells within this much (m) of a blob's highest cell count as its top.
pub const TOP_TOLERANCE_M: f32 = 0.005;
/// With the fingers' footprints checked: the open fingers must be able to go at least this
/// far below the target's top before they land on anything (m), or the blob is passed over.
pub const MIN_FINGER_DEPTH_M: f64 = 0.01;
/// With the fingers' footprints checked: a finger depth this large (m, the grasp's own depth
/// below the surface) is as good as any; among the rotations that reach it, the one nearest
/// the blob's minor axis wins.
pub const FULL_FINGER_DEPTH_M: f64 = 0.03;

fn action(rotation_index: u32, row: usize, col: usize) -> Action {
    Action {
        rotation_index,
        row: row as u32,
        col: col as u32,
        primitive: 0,
    }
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
/// [`TOP_TOLERANCE_M`] of the highest, the one nearest their centroid is taken. A blob whose
/// grasp is in `excluded` (it just failed on this unchanged scene) gives way to the next
/// largest. `None` when no cell stands above 1 cm or every blob's grasp is excluded.
pub fn heuristic_action(
    hm: &Heightmap,
    num_rotations: u32,
    span_deg: f64,
    excluded: &[Exclusion],
) -> Option<HeuristicGrasp> {
    heuristic_action_with(hm, num_rotations, span_deg, excluded, None)
}

/// [`heuristic_action`], and with `fingers` the open fingers' footprints checked against the
/// heightmap, as a real cell with a force-limited arm must: at the blob's top cell, the
/// rotation whose fingers can go deepest before landing on anything (up to
/// [`FULL_FINGER_DEPTH_M`]; ties to the one nearest the minor axis); where that failed on
/// the unchanged scene, the next such rotation; a blob where no rotation reaches
/// [`MIN_FINGER_DEPTH_M`] gives way to the next.
pub fn heuristic_action_with(
    hm: &Heightmap,
    num_rotations: u32,
    span_deg: f64,
    excluded: &[Exclusion],
    fingers: Option<&OpenFingers>,
) -> Option<HeuristicGrasp> {
    blobs(hm)
        .iter()
        .filter_map(|b| blob_grasp(hm, b, num_rotations, span_deg))
        .flat_map(|g| match fingers {
            None => vec![g],
            Some(f) => clear_rotations(hm, g, f, num_rotations, span_deg),
        })
        .find(|g| !is_excluded(&g.action, excluded, num_rotations))
}

/// The grasp `g` at each rotation whose open fingers go at least [`MIN_FINGER_DEPTH_M`] deep
/// at its cell, best first (see [`heuristic_action_with`]).
fn clear_rotations(
    hm: &Heightmap,
    g: HeuristicGrasp,
    fingers: &OpenFingers,
    num_rotations: u32,
    span_deg: f64,
) -> Vec<HeuristicGrasp> {
    let (row, col) = (g.action.row as usize, g.action.col as usize);
    let (x, y) = pixel_to_world(&hm.workspace, hm.cell_m, row, col);
    let top = hm.at(row, col) as f64;
    let n = num_rotations.max(1);
    // Angular distance between closing axes (a parallel jaw is the same turned by π).
    let off_axis = |yaw: f64| {
        let d = (yaw - g.yaw_rad).rem_euclid(std::f64::consts::PI);
        d.min(std::f64::consts::PI - d)
    };
    let mut turns: Vec<(u32, f64, f64)> = (0..n)
        .map(|k| {
            let yaw = rotation_to_yaw(k as usize, n as usize, span_deg);
            let depth = (top - fingers.floor_height_m(hm, x, y, yaw)).min(FULL_FINGER_DEPTH_M);
            (k, yaw, depth)
        })
        .filter(|t| t.2 >= MIN_FINGER_DEPTH_M)
        .collect();
    // Deeper first (to the millimetre); then nearer the minor axis (so a clear scene keeps
    // its choice).
    turns.sort_by(|a, b| {
        (b.2 * 1e3)
            .round()
            .total_cmp(&(a.2 * 1e3).round())
            .then(off_axis(a.1).total_cmp(&off_axis(b.1)))
    });
    turns
        .into_iter()
        .map(|(rot, yaw, _)| HeuristicGrasp {
            action: action(rot, row, col),
            yaw_rad: yaw,
        })
        .collect()
}

/// The grasp the heuristic takes on one blob.
fn blob_grasp(
    hm: &Heightmap,
    blob: &Blob,
    num_rotations: u32,
    span_deg: f64,
) -> Option<HeuristicGrasp> {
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

/// The heuristic as a [`Policy`].
#[derive(Debug, Clone, Default)]
pub struct HeuristicPolicy {
    /// The open fingers whose footprints are checked (see [`heuristic_action_with`]): on an
    /// arm that cannot press through what its fingers land on (guarded moves or the finger
    /// clearance check), the heuristic plans around its neighbours.
    pub fingers: Option<OpenFingers>,
}

impl HeuristicPolicy {
    pub fn for_config(config: &ipc_types::Config) -> Self {
        let c = &config.controller;
        let honest = c.guard_force_n > 0.0 || c.finger_clearance_m >= 0.0;
        Self {
            fingers: honest.then(|| OpenFingers::from_config(&config.robot)),
        }
    }
}

impl Policy for HeuristicPolicy {
    fn choose(&mut self, ctx: &Context, rng: &mut rand::rngs::StdRng) -> Decision {
        let hm = &ctx.obs.heightmap;
        let (n, span) = (ctx.num_rotations, ctx.span_deg);
        let fingers = self.fingers.as_ref();
        let g = heuristic_action_with(hm, n, span, ctx.excluded, fingers)
            // Every clear grasp failed on this scene (or none has room for the fingers): the
            // plain choice where it has not failed, then the best one again rather than
            // nothing.
            .or_else(|| heuristic_action(hm, n, span, ctx.excluded))
            .or_else(|| heuristic_action_with(hm, n, span, &[], fingers))
            .or_else(|| heuristic_action(hm, n, span, &[]));
        let action = match g {
            Some(g) => g.action,
            // Nothing above 1 cm (evaluation stops on an empty workspace before this).
            None => super::random::random_action(hm, ctx.num_rotations, rng),
        };
        Decision::baseline(ctx.obs, action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{closing_axis, rotation_to_yaw};

    fn empty() -> Heightmap {
        Heightmap::empty_default()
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
        let g = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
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
        let g = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
        assert_eq!(g.action.rotation_index, 0);
        let (x, _) = closing(0);
        assert!((x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn with_the_fingers_checked_a_neighbour_on_the_minor_axis_turns_the_grasp() {
        let fingers = OpenFingers::from_config(&ipc_types::Config::default().robot);
        let mut hm = empty();
        // A 3 cm × 6 cm block (long along y: closed along x) and, 2 cm beside it along x, a
        // smaller one as tall: an open finger closing along x would land on its top.
        fill(&mut hm, 95..125, 100..115, 0.04);
        fill(&mut hm, 100..120, 125..135, 0.04);
        let plain = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
        assert_eq!(plain.action.rotation_index, 0, "{plain:?}");
        let checked = heuristic_action_with(&hm, 16, 180.0, &[], Some(&fingers)).unwrap();
        assert_eq!(
            (checked.action.row, checked.action.col),
            (plain.action.row, plain.action.col),
            "the same cell"
        );
        assert_ne!(checked.action.rotation_index, 0, "turned off the neighbour");
        let (tx, ty) = pixel_to_world(
            &hm.workspace,
            hm.cell_m,
            checked.action.row as usize,
            checked.action.col as usize,
        );
        assert!(fingers.floor_height_m(&hm, tx, ty, checked.yaw_rad) < 0.04 - MIN_FINGER_DEPTH_M);
        // That grasp failed on the unchanged scene: the next clear rotation, same cell.
        let failed = [crate::policy::Exclusion::failed(checked.action)];
        let again = heuristic_action_with(&hm, 16, 180.0, &failed, Some(&fingers)).unwrap();
        assert_eq!(
            (again.action.row, again.action.col),
            (checked.action.row, checked.action.col)
        );
        assert!(!is_excluded(&again.action, &failed, 16), "{again:?}");
        // Boxed in on every side as tall as itself: no rotation has room, the next blob (the
        // neighbour, which has room) is taken instead.
        let mut boxed = empty();
        fill(&mut boxed, 70..150, 70..150, 0.04);
        fill(&mut boxed, 104..116, 104..116, 0.045);
        fill(&mut boxed, 10..20, 10..20, 0.03);
        let g = heuristic_action_with(&boxed, 16, 180.0, &[], Some(&fingers)).unwrap();
        assert!(g.action.row < 20 && g.action.col < 20, "{g:?}");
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
        let g = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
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
        let g = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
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
        assert!(heuristic_action(&empty(), 16, 180.0, &[]).is_none());
    }

    #[test]
    fn a_blob_whose_grasp_just_failed_gives_way_to_the_next() {
        let mut hm = empty();
        fill(&mut hm, 20..60, 20..60, 0.03); // the largest
        fill(&mut hm, 150..170, 150..170, 0.03);
        let first = heuristic_action(&hm, 16, 180.0, &[]).unwrap();
        assert!(first.action.row < 60);
        let next = heuristic_action(&hm, 16, 180.0, &[Exclusion::failed(first.action)]).unwrap();
        assert!(next.action.row >= 150, "{next:?}");
        assert!(heuristic_action(
            &hm,
            16,
            180.0,
            &[
                Exclusion::failed(first.action),
                Exclusion::failed(next.action)
            ]
        )
        .is_none());
    }
}
