//! The learning signal the robot can observe: reward from the gripper, scene change and an
//! empty workspace from heightmaps. Nothing here reads the simulator's ground truth.
//!
//! # Reward (the paper's, not VPG's)
//! 1 for an object grasped and placed in the bin, 0.5 for a failed grasp whose fingers
//! touched an object (the gripper's object-detected flag during the close or lift), 0 for a
//! grasp that touched nothing. A scene change without contact earns nothing: the pick-to-place
//! paper gives 0.5 only for a touched object, and VPG's 0.5-for-change is its *push* reward,
//! which a grasp-only agent has no push to earn; a push-and-grasp agent earns it for a push
//! ([`push_reward`]). Scene change still matters for the target:
//! the learner bootstraps on max Q(s′) only when the scene changed (`SCENE_CHANGED`).

/// Reward of a grasp: 1 held and placed; 0.5 touched an object without a place; 0 otherwise.
pub fn reward(contact: bool, placed: bool) -> f32 {
    if placed {
        1.0
    } else if contact {
        0.5
    } else {
        0.0
    }
}

/// Reward of a push: VPG's 0.5 when it changed the scene (the heightmap test below), except
/// that a push that lost objects ([`area_lost`]) earns 0: the workspace has no walls, and a
/// push rewarded for any change learns to push objects off its edge. A push never places, so
/// it never earns the grasp's 1.
pub fn push_reward(scene_changed: bool, area_lost: bool) -> f32 {
    if scene_changed && !area_lost {
        0.5
    } else {
        0.0
    }
}

/// Cells standing more than `height_m` above the table.
pub fn occupied_cells(depth: &[f32], height_m: f64) -> usize {
    depth.iter().filter(|d| (**d as f64) > height_m).count()
}

/// The occupied area shrank by more than `cells` cells between `before` and `after`: objects
/// left the camera's view or came to rest on each other. Only a grasp removes objects on
/// purpose, so after a push this is a loss.
pub fn area_lost(before: &[f32], after: &[f32], height_m: f64, cells: u32) -> bool {
    occupied_cells(before, height_m) > occupied_cells(after, height_m) + cells as usize
}

/// VPG's change test: more than `cells` cells differ by more than `height_m`.
pub fn heightmap_changed(a: &[f32], b: &[f32], height_m: f64, cells: u32) -> bool {
    if a.len() != b.len() {
        return true;
    }
    let n = a
        .iter()
        .zip(b)
        .filter(|(x, y)| ((**x - **y).abs() as f64) > height_m)
        .count();
    n > cells as usize
}

/// The height above the table (m) that counts a cell as occupied for [`workspace_empty`]
/// (VPG's 2 cm).
pub const EMPTY_HEIGHT_M: f64 = 0.02;

/// The workspace looks empty: fewer than `cells` cells stand above [`EMPTY_HEIGHT_M`].
pub fn workspace_empty(depth: &[f32], cells: u32) -> bool {
    occupied_cells(depth, EMPTY_HEIGHT_M) < cells as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn change_detection_counts_cells_above_the_height_threshold() {
        let a = vec![0.0f32; 1000];
        let mut b = a.clone();
        for v in b.iter_mut().take(300) {
            *v = 0.02;
        }
        assert!(
            !heightmap_changed(&a, &b, 0.01, 300),
            "exactly 300 is not more"
        );
        b[300] = 0.02;
        assert!(heightmap_changed(&a, &b, 0.01, 300));
        let small: Vec<f32> = a.iter().map(|_| 0.009).collect();
        assert!(!heightmap_changed(&a, &small, 0.01, 300), "below 1 cm");
    }

    #[test]
    fn a_push_earns_one_half_for_a_change_and_nothing_for_a_loss() {
        assert_eq!(push_reward(true, false), 0.5);
        assert_eq!(push_reward(false, false), 0.0);
        assert_eq!(push_reward(true, true), 0.0, "objects lost");
    }

    #[test]
    fn area_lost_counts_occupied_cells_that_disappear() {
        let mut before = vec![0.0f32; 1000];
        for v in before.iter_mut().take(400) {
            *v = 0.05;
        }
        // Moved, not lost: the same footprint elsewhere.
        let mut moved = vec![0.0f32; 1000];
        for v in moved.iter_mut().skip(500).take(400) {
            *v = 0.05;
        }
        assert!(!area_lost(&before, &moved, 0.01, 200));
        // 200 cells fewer is not more than 200; 201 is.
        let mut shrunk = before.clone();
        for v in shrunk.iter_mut().take(200) {
            *v = 0.0;
        }
        assert!(!area_lost(&before, &shrunk, 0.01, 200));
        shrunk[200] = 0.005;
        assert!(
            area_lost(&before, &shrunk, 0.01, 200),
            "below the height counts as empty"
        );
        assert!(!area_lost(&shrunk, &before, 0.01, 200), "growth is no loss");
    }

    #[test]
    fn rewards_follow_the_paper() {
        assert_eq!(reward(false, false), 0.0);
        assert_eq!(reward(true, false), 0.5, "touched, not placed");
        assert_eq!(reward(true, true), 1.0);
        assert_eq!(reward(false, true), 1.0);
    }

    /// The smallest footprint a lone object of the catalogue leaves above 2 cm: a half-disc
    /// (⌀ 61 mm, 25 mm thick) lying on its flat face, arc up. VPG's 300 cells call it empty
    /// (measured on tilted-medium-03: 297–299 cells, the run ended with the object left).
    #[test]
    fn a_half_disc_lying_arc_up_is_not_an_empty_workspace_under_the_default_threshold() {
        let (side, cell_m, radius_m) = (224usize, 0.002f64, 0.0305f64);
        let mut depth = vec![0.0f32; side * side];
        for row in 100..(100 + (0.025 / cell_m) as usize) {
            for col in 0..side {
                let x_m = (col as f64 + 0.5) * cell_m - 0.224;
                if x_m.abs() < radius_m {
                    depth[row * side + col] = (radius_m * radius_m - x_m * x_m).sqrt() as f32;
                }
            }
        }
        let cells = occupied_cells(&depth, EMPTY_HEIGHT_M);
        assert!(cells > 200 && cells < 300, "{cells} cells above 2 cm");
        assert!(workspace_empty(&depth, 300), "VPG's threshold misses it");
        let default = ipc_types::config::ControllerConfig::default().empty_workspace_cells;
        assert!(!workspace_empty(&depth, default));
        assert!(workspace_empty(&vec![0.0f32; side * side], default));
    }

    #[test]
    fn workspace_emptiness() {
        let mut depth = vec![0.0f32; 224 * 224];
        for v in depth.iter_mut().take(299) {
            *v = 0.04;
        }
        assert!(workspace_empty(&depth, 300));
        depth[299] = 0.04;
        assert!(!workspace_empty(&depth, 300));
    }
}
