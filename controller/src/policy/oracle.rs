//! The oracle grasp planner: **sim-only, NOT deployable**. It plans from the simulator's
//! ground-truth object poses and sizes ([`ObjectTruth`]), which no real cell has, and exists
//! only as a ceiling in evaluation beside the learned model and the heuristic: how well a
//! grasp chosen with perfect knowledge of the scene does in this cell's physics.
//!
//! The plan: among the objects whose centre lies in the heightmap's workspace, the one whose
//! top is highest first (piles are unstacked from the top), grasped at its centre's cell with
//! the rotation whose closing axis meets the object's narrowest horizontal width.

use ipc_types::conventions::closing_axis;
use ipc_types::messages::{Action, ObjectTruth};
use ipc_types::{rotation_to_yaw, world_to_pixel};

use rand::rngs::StdRng;

use super::{is_excluded, Context, Decision, Exclusion, Policy};
use crate::observation::Heightmap;

/// Clearance (m) the open fingers keep around an object: one fits when its width along the
/// closing axis is at most the gripper's opening minus this.
pub const FIT_MARGIN_M: f64 = 0.005;
/// Widths closer than this (m) count as equal: the lower rotation index wins the tie.
const WIDTH_TIE_M: f64 = 1e-9;

/// The object's axes in the world (columns of its rotation matrix), `None` for a quaternion
/// that is not finite or has no length.
fn world_axes(o: &ObjectTruth) -> Option<[[f64; 3]; 3]> {
    let [x, y, z, w] = o.orientation_xyzw.map(f64::from);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if !n.is_finite() || n < 1e-6 {
        return None;
    }
    let (x, y, z, w) = (x / n, y / n, z / n, w / n);
    Some([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + z * w),
            2.0 * (x * z - y * w),
        ],
        [
            2.0 * (x * y - z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + x * w),
        ],
        [
            2.0 * (x * z + y * w),
            2.0 * (y * z - x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

fn half_extents(o: &ObjectTruth) -> Option<[f64; 3]> {
    let h = o.half_extents_m.map(f64::from);
    h.iter().all(|v| v.is_finite() && *v >= 0.0).then_some(h)
}

/// Width (m) of the object's oriented bounding box along the horizontal unit vector `d`:
/// `2 · Σ_i |d · axis_i| · h_i`. `None` for a corrupt pose or size.
pub fn width_along(o: &ObjectTruth, d: (f64, f64)) -> Option<f64> {
    let axes = world_axes(o)?;
    let h = half_extents(o)?;
    Some(
        2.0 * axes
            .iter()
            .zip(h)
            .map(|(a, h)| (d.0 * a[0] + d.1 * a[1]).abs() * h)
            .sum::<f64>(),
    )
}

/// World height (m) of the top of the object's oriented bounding box.
pub fn top_z(o: &ObjectTruth) -> Option<f64> {
    let axes = world_axes(o)?;
    let h = half_extents(o)?;
    let z = f64::from(o.position_m[2]);
    z.is_finite()
        .then(|| z + axes.iter().zip(h).map(|(a, h)| a[2].abs() * h).sum::<f64>())
}

/// The rotation index (of `num_rotations` over `span_deg`) whose closing axis meets the
/// object's narrowest width, with that width (m). `None` without rotations or for a corrupt
/// object.
pub fn narrowest_rotation(
    o: &ObjectTruth,
    num_rotations: u32,
    span_deg: f64,
) -> Option<(u32, f64)> {
    let mut best: Option<(u32, f64)> = None;
    for r in 0..num_rotations {
        let yaw = rotation_to_yaw(r as usize, num_rotations as usize, span_deg);
        let w = width_along(o, closing_axis(yaw))?;
        if !w.is_finite() {
            return None;
        }
        if best.is_none_or(|(_, b)| w < b - WIDTH_TIE_M) {
            best = Some((r, w));
        }
    }
    best
}

/// The oracle's grasp (sim-only ground truth, never deployable): the topmost object whose
/// centre lies in `hm`'s workspace (x–y square and z range), at its centre's cell, with the
/// rotation across its narrowest width. Objects whose narrowest width exceeds
/// `gripper_max_width_m − FIT_MARGIN_M`, and actions in `excluded` (or next to one:
/// [`super::is_excluded`]), are passed over for the next object down. `None` when
/// no object is left.
pub fn oracle_action(
    objects: &[ObjectTruth],
    hm: &Heightmap,
    num_rotations: u32,
    span_deg: f64,
    gripper_max_width_m: f64,
    excluded: &[Exclusion],
) -> Option<Action> {
    if num_rotations == 0 || !span_deg.is_finite() {
        return None;
    }
    let ws = &hm.workspace;
    let fits = gripper_max_width_m - FIT_MARGIN_M;
    let mut candidates: Vec<(f64, Action)> = objects
        .iter()
        .filter_map(|o| {
            let [x, y, z] = o.position_m.map(f64::from);
            if !(z >= ws.z_min_m && z <= ws.z_max_m) {
                return None;
            }
            let (row, col) = world_to_pixel(ws, hm.cell_m, x, y)?;
            if row >= hm.rows || col >= hm.cols {
                return None;
            }
            let top = top_z(o)?;
            let (rotation_index, width) = narrowest_rotation(o, num_rotations, span_deg)?;
            (width <= fits).then_some((
                top,
                Action {
                    rotation_index,
                    row: row as u32,
                    col: col as u32,
                    primitive: 0,
                },
            ))
        })
        .collect();
    // Topmost first; equal tops keep the simulator's order.
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0));
    candidates
        .into_iter()
        .map(|(_, a)| a)
        .find(|a| !is_excluded(a, excluded, num_rotations))
}

pub struct OraclePolicy {
    pub gripper_max_width_m: f64,
}

impl Policy for OraclePolicy {
    fn choose(&mut self, ctx: &Context, rng: &mut StdRng) -> Decision {
        let hm = &ctx.obs.heightmap;
        let planned = ctx.truth.and_then(|objects| {
            oracle_action(
                objects,
                hm,
                ctx.num_rotations,
                ctx.span_deg,
                self.gripper_max_width_m,
                ctx.excluded,
            )
        });
        match planned {
            Some(a) => Decision::baseline(ctx.obs, a),
            // No ground truth (not a simulator) or nothing graspable: the heuristic's choice.
            None => super::heuristic::HeuristicPolicy::default().choose(ctx, rng),
        }
    }

    fn needs_ground_truth(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::messages::object_shape;
    use ipc_types::{WorkspaceBounds, HEIGHTMAP_CELL_M, HEIGHTMAP_SIZE};

    const GRIPPER_M: f64 = 0.085;

    fn hm() -> Heightmap {
        Heightmap {
            rows: HEIGHTMAP_SIZE,
            cols: HEIGHTMAP_SIZE,
            cell_m: HEIGHTMAP_CELL_M,
            workspace: WorkspaceBounds::DEFAULT,
            depth: vec![0.0; HEIGHTMAP_SIZE * HEIGHTMAP_SIZE],
        }
    }

    /// A box of full size `size` at `p`, turned by `yaw` about z after `pitch` about y.
    fn object(p: [f64; 3], size: [f64; 3], yaw: f64, pitch: f64) -> ObjectTruth {
        let (sy, cy) = (yaw / 2.0).sin_cos();
        let (sp, cp) = (pitch / 2.0).sin_cos();
        // q = q_yaw(z) · q_pitch(y)
        let q = [-sy * sp, cy * sp, sy * cp, cy * cp];
        ObjectTruth {
            position_m: p.map(|v| v as f32),
            orientation_xyzw: q.map(|v| v as f32),
            half_extents_m: size.map(|v| (v / 2.0) as f32),
            shape: object_shape::BRICK,
            _pad: 0,
        }
    }

    /// The cell of an object's centre as the planner sees it (f32 positions).
    fn cell(o: &ObjectTruth) -> (u32, u32) {
        let [x, y, _] = o.position_m.map(f64::from);
        let (r, c) = world_to_pixel(&WorkspaceBounds::DEFAULT, HEIGHTMAP_CELL_M, x, y)
            .expect("inside the workspace");
        (r as u32, c as u32)
    }

    fn plan(objects: &[ObjectTruth], excluded: &[Exclusion]) -> Option<Action> {
        oracle_action(objects, &hm(), 16, 180.0, GRIPPER_M, excluded)
    }

    const BRICK: [f64; 3] = [0.10, 0.05, 0.05];
    const CUBE: [f64; 3] = [0.05, 0.05, 0.05];

    #[test]
    fn rotated_brick_is_grasped_across_its_short_side_at_its_centre() {
        // Long side along 22.5°: the fingers must close along 112.5°, rotation 10 of 16/180°.
        let brick = object([0.5, 0.02, 0.025], BRICK, 22.5f64.to_radians(), 0.0);
        let a = plan(&[brick], &[]).expect("a grasp");
        assert_eq!(a.rotation_index, 10);
        assert_eq!((a.row, a.col), cell(&brick));
        let w = width_along(&brick, closing_axis(rotation_to_yaw(10, 16, 180.0))).unwrap();
        assert!((w - 0.05).abs() < 1e-6, "{w}");
        // Over 360° the two opposite closing directions tie: the lower index wins.
        let a = oracle_action(&[brick], &hm(), 16, 360.0, GRIPPER_M, &[]).unwrap();
        assert_eq!(a.rotation_index, 5);
        // Unturned, it closes along y (rotation 8 = 90°).
        let a = plan(&[object([0.5, 0.0, 0.025], BRICK, 0.0, 0.0)], &[]).unwrap();
        assert_eq!(a.rotation_index, 8);
    }

    #[test]
    fn higher_of_two_stacked_objects_is_chosen() {
        let bottom = object([0.45, -0.05, 0.025], BRICK, 0.0, 0.0);
        let top = object([0.46, -0.05, 0.075], CUBE, 0.3, 0.0);
        let a = plan(&[bottom, top], &[]).unwrap();
        assert_eq!((a.row, a.col), cell(&top));
        // A brick standing on its end (centre 5 cm up) tops a cube whose centre is higher.
        let standing = object([0.6, 0.1, 0.05], BRICK, 0.0, std::f64::consts::FRAC_PI_2);
        let cube = object([0.4, 0.1, 0.06], CUBE, 0.0, 0.0);
        assert!((top_z(&standing).unwrap() - 0.10).abs() < 1e-6);
        assert!((top_z(&cube).unwrap() - 0.085).abs() < 1e-6);
        let a = plan(&[cube, standing], &[]).unwrap();
        assert_eq!((a.row, a.col), cell(&standing));
        // Its footprint is 5 × 5 cm: it fits either way.
        assert!((narrowest_rotation(&standing, 16, 180.0).unwrap().1 - 0.05).abs() < 1e-6);
    }

    #[test]
    fn objects_outside_the_workspace_are_ignored() {
        let in_bin = object([0.0, -0.5, 0.3], CUBE, 0.0, 0.0);
        let beside = object([0.2, 0.0, 0.2], CUBE, 0.0, 0.0);
        let too_high = object([0.5, 0.1, 0.5], CUBE, 0.0, 0.0);
        let inside = object([0.5, 0.1, 0.025], CUBE, 0.0, 0.0);
        assert_eq!(plan(&[in_bin, beside, too_high], &[]), None);
        let a = plan(&[in_bin, beside, too_high, inside], &[]).unwrap();
        assert_eq!((a.row, a.col), cell(&inside));
        assert_eq!(plan(&[], &[]), None);
        assert_eq!(
            oracle_action(&[inside], &hm(), 0, 180.0, GRIPPER_M, &[]),
            None
        );
    }

    #[test]
    fn too_wide_objects_are_skipped() {
        // 10 cm across every horizontal direction: over the 8 cm the open gripper allows.
        let wide = object([0.5, 0.0, 0.05], [0.10, 0.10, 0.10], 0.2, 0.0);
        let small = object([0.4, 0.0, 0.025], CUBE, 0.0, 0.0);
        assert_eq!(plan(&[wide], &[]), None);
        let a = plan(&[wide, small], &[]).unwrap();
        assert_eq!((a.row, a.col), cell(&small));
        // 8.2 cm wide misses the 5 mm margin of an 8.5 cm gripper, 7.9 cm passes.
        let snug = object([0.5, 0.0, 0.04], [0.079, 0.12, 0.04], 0.0, 0.0);
        let tight = object([0.5, 0.0, 0.04], [0.082, 0.12, 0.04], 0.0, 0.0);
        assert_eq!(plan(&[snug], &[]).map(|a| a.rotation_index), Some(0));
        assert_eq!(plan(&[tight], &[]), None);
        // A corrupt quaternion is no object.
        let mut corrupt = small;
        corrupt.orientation_xyzw = [0.0; 4];
        assert_eq!(plan(&[corrupt], &[]), None);
    }

    #[test]
    fn excluded_action_falls_back_to_the_next_object() {
        let top = object([0.46, -0.05, 0.075], CUBE, 0.0, 0.0);
        let low = object([0.6, 0.1, 0.025], BRICK, 0.0, 0.0);
        let first = plan(&[top, low], &[]).unwrap();
        assert_eq!((first.row, first.col), cell(&top));
        let second = plan(&[top, low], &[Exclusion::failed(first)]).unwrap();
        assert_eq!((second.row, second.col), cell(&low));
        // A neighbour of the failed action (the policies' shared exclusion rule) still
        // counts as the same action ...
        let near = Action {
            row: first.row + super::super::EXCLUSION_RADIUS_CELLS,
            col: first.col - super::super::EXCLUSION_RADIUS_CELLS,
            ..first
        };
        assert_eq!(plan(&[top, low], &[Exclusion::failed(near)]), Some(second));
        // ... one cell further, or two rotation steps away, does not.
        let far = Action {
            row: first.row + super::super::EXCLUSION_RADIUS_CELLS + 1,
            ..first
        };
        let turned = Action {
            rotation_index: (first.rotation_index + 2) % 16,
            ..first
        };
        let failed = |a: &[Action]| a.iter().copied().map(Exclusion::failed).collect::<Vec<_>>();
        assert_eq!(plan(&[top, low], &failed(&[far, turned])), Some(first));
        assert_eq!(plan(&[top, low], &failed(&[first, second])), None);
    }
}
