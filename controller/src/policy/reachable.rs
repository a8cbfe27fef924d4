//! Which grasps the open fingers can reach: a grasp whose fingers would land on something in
//! the heightmap stops above it ([`crate::finger_clearance`]); when that leaves less than
//! [`MIN_GRIP_DEPTH_M`] of the target between the fingertips, the grasp cannot hold and a
//! greedy policy passes over it (`controller.reachable_grasps_only`). Read from the robot's own
//! heightmap, like the check it mirrors.

use ipc_types::config::Config;
use ipc_types::messages::Action;

use crate::episode::grasp_target;
use crate::finger_clearance::{clear_tip_z, plain_tip_z, OpenFingers};
use crate::observation::Observation;

/// Least depth below the target's surface the fingertips must reach (m) when the fingers were
/// raised: a 1 cm band of a block is about the least parallel jaws hold by friction.
pub const MIN_GRIP_DEPTH_M: f64 = 0.01;

/// The grasp geometry of a config, for [`GraspReach::reaches`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspReach {
    pub fingers: OpenFingers,
    pub finger_clearance_m: f64,
    pub grasp_depth_below_surface_m: f64,
    pub table_height_m: f64,
    pub table_clearance_m: f64,
    pub span_deg: f64,
}

impl GraspReach {
    /// `None` unless the config asks for it and keeps the fingers clear.
    pub fn for_config(c: &Config) -> Option<GraspReach> {
        let k = &c.controller;
        (k.reachable_grasps_only && k.finger_clearance_m >= 0.0).then(|| GraspReach {
            fingers: OpenFingers::from_config(&c.robot),
            finger_clearance_m: k.finger_clearance_m,
            grasp_depth_below_surface_m: k.grasp_depth_below_surface_m,
            table_height_m: k.table_height_m,
            table_clearance_m: k.table_clearance_m,
            span_deg: c.model.rotation_span_deg,
        })
    }

    /// Whether grasp `a` reaches deep enough (always true for a push or off the heightmap:
    /// those are judged where they are executed).
    pub fn reaches(&self, obs: &Observation, a: &Action) -> bool {
        if a.is_push() {
            return true;
        }
        let hm = &obs.heightmap;
        let rotations = obs.proposal.num_rotations.max(1);
        let Some((x, y, surface_z, yaw)) =
            grasp_target(hm, a, rotations, self.span_deg, self.table_height_m)
        else {
            return true;
        };
        let plain = plain_tip_z(
            surface_z,
            self.grasp_depth_below_surface_m,
            self.table_height_m,
            self.table_clearance_m,
        );
        let floor = self.table_height_m + self.fingers.floor_height_m(hm, x, y, yaw);
        let tip = clear_tip_z(plain, floor, self.finger_clearance_m);
        tip <= plain || tip <= surface_z - MIN_GRIP_DEPTH_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observation::Heightmap;
    use crate::policy::model::greedy_where;
    use ipc_types::messages::primitive;

    /// Two 5 cm blocks 4 cm high touching along x (columns): centres at (112, 112), (112, 137).
    fn pair() -> Observation {
        let hm = Heightmap::with_blocks(&[(112, 112), (112, 137)], 12, 0.04);
        Observation::fake(1, hm, 112, 112, 0.9)
    }

    fn reach() -> GraspReach {
        let mut c = Config::default();
        c.controller.finger_clearance_m = 0.005;
        c.controller.reachable_grasps_only = true;
        GraspReach::for_config(&c).unwrap()
    }

    fn grasp(rotation_index: u32) -> Action {
        Action {
            rotation_index,
            row: 112,
            col: 112,
            primitive: primitive::GRASP,
        }
    }

    #[test]
    fn a_grasp_with_a_finger_over_the_touching_neighbour_does_not_reach() {
        let obs = pair();
        // Rotation 0 closes along x: one finger stands on the neighbour, 4 cm up, so the tips
        // stop 4.5 cm up, above the target's 4 cm surface.
        assert!(!reach().reaches(&obs, &grasp(0)));
        // Rotation 8 (90°) closes along y, over bare table on both sides.
        assert!(reach().reaches(&obs, &grasp(8)));
        // Off unless asked for, and never with the fingers unchecked.
        assert!(GraspReach::for_config(&Config::default()).is_none());
        let mut c = Config::default();
        c.controller.reachable_grasps_only = true;
        assert!(GraspReach::for_config(&c).is_none());
    }

    #[test]
    fn greedy_passes_over_an_unreachable_best_grasp_for_the_best_reachable_one() {
        let mut obs = pair();
        let n = 224 * 224;
        let mut q = vec![0.0f32; 16 * n];
        q[112 * 224 + 112] = 0.9; // rotation 0 at the first block: the proposal, unreachable
        q[8 * n + 112 * 224 + 112] = 0.8; // rotation 8, the same cell: reachable
        obs.qmaps = q;
        let r = reach();
        let d = greedy_where(&obs, &[], |a| r.reaches(&obs, a));
        assert_eq!(d.action, grasp(8));
        assert!((d.predicted_q - 0.8).abs() < 1e-6);
        assert_eq!(greedy_where(&obs, &[], |_| true).action, grasp(0));
    }
}
