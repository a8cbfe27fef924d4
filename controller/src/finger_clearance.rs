//! Where the open fingers would land: the highest heightmap cell under either finger's
//! footprint at a grasp pose (and under the palm above them, which a tall target meets). The arm is position-controlled, so a descent that reaches a
//! neighbouring block drives the finger into it with whatever force it takes; a real cell
//! checks the gripper against the depth image and stops above. Read from the robot's own
//! heightmap, never the simulator's truth.

use crate::observation::Heightmap;

/// How far each footprint is grown on every side (m): one 2 mm heightmap cell, for the
/// camera's calibration and the heightmap's sampling.
pub const FOOTPRINT_MARGIN_M: f64 = 0.002;

/// The open gripper as seen from above: two fingers, each `thickness_m` thick outward from
/// its pad and `width_m` wide, the pads `open_width_m` apart along the closing axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenFingers {
    pub open_width_m: f64,
    pub thickness_m: f64,
    pub width_m: f64,
}

impl OpenFingers {
    pub fn from_config(robot: &ipc_types::config::RobotConfig) -> Self {
        Self {
            open_width_m: robot.gripper_max_width_m,
            thickness_m: robot.gripper_finger_thickness_m,
            width_m: robot.gripper_finger_width_m,
        }
    }

    /// The highest heightmap value (m above the table) under either open finger with the tool
    /// point at (`x`, `y`) and the fingers closing along (cos `yaw`, sin `yaw`); 0 where the
    /// footprints see only table, unknown cells or lie off the heightmap.
    pub fn floor_height_m(&self, hm: &Heightmap, x: f64, y: f64, yaw: f64) -> f64 {
        let along = (
            self.open_width_m / 2.0 - FOOTPRINT_MARGIN_M,
            self.open_width_m / 2.0 + self.thickness_m + FOOTPRINT_MARGIN_M,
        );
        highest_under(
            hm,
            x,
            y,
            yaw,
            along,
            self.width_m / 2.0 + FOOTPRINT_MARGIN_M,
        )
    }
}

/// The gripper's palm as seen from above, and how far its bottom is above the fingertips.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Palm {
    /// Along the closing axis (m).
    pub length_m: f64,
    /// Across it (m).
    pub width_m: f64,
    /// Fingertips → palm bottom (m): the fingers' length.
    pub above_tips_m: f64,
}

impl Palm {
    pub fn from_config(robot: &ipc_types::config::RobotConfig) -> Self {
        Self {
            length_m: robot.gripper_palm_size_m[0],
            width_m: robot.gripper_palm_size_m[1],
            above_tips_m: robot.tool_length_m - robot.gripper_palm_height_m,
        }
    }

    /// The highest heightmap value (m above the table) under the palm with the tool point at
    /// (`x`, `y`) and the fingers closing along (cos `yaw`, sin `yaw`), between the fingers
    /// included (what a tall or tilted target raises there, the palm meets on the way down).
    pub fn floor_height_m(&self, hm: &Heightmap, x: f64, y: f64, yaw: f64) -> f64 {
        let along = (0.0, self.length_m / 2.0 + FOOTPRINT_MARGIN_M);
        highest_under(
            hm,
            x,
            y,
            yaw,
            along,
            self.width_m / 2.0 + FOOTPRINT_MARGIN_M,
        )
    }
}

/// The highest heightmap value (m above the table) over the cells whose centres lie
/// `along.0 ≤ |a| ≤ along.1` along the axis (cos `yaw`, sin `yaw`) through (`x`, `y`) and
/// `|b| ≤ across` across it: one footprint either side of the centre (or one across it when
/// `along.0` is 0). 0 where it sees only table, unknown cells or lies off the heightmap.
fn highest_under(hm: &Heightmap, x: f64, y: f64, yaw: f64, along: (f64, f64), across: f64) -> f64 {
    let (s, c) = yaw.sin_cos();
    // Every cell whose centre falls inside a footprint, over their bounding box.
    let reach = along.1.hypot(across);
    let ws = &hm.workspace;
    let col_of = |wx: f64| ((wx - ws.x_min_m) / hm.cell_m).floor();
    let row_of = |wy: f64| ((wy - ws.y_min_m) / hm.cell_m).floor();
    let clamp = |v: f64, n: usize| v.clamp(0.0, n as f64 - 1.0) as usize;
    let (c0, c1) = (
        clamp(col_of(x - reach), hm.cols),
        clamp(col_of(x + reach), hm.cols),
    );
    let (r0, r1) = (
        clamp(row_of(y - reach), hm.rows),
        clamp(row_of(y + reach), hm.rows),
    );
    let mut floor = 0.0f64;
    for r in r0..=r1 {
        for col in c0..=c1 {
            let (wx, wy) = ipc_types::pixel_to_world(ws, hm.cell_m, r, col);
            let (dx, dy) = (wx - x, wy - y);
            let a = (dx * c + dy * s).abs();
            let b = (-dx * s + dy * c).abs();
            if a >= along.0 && a <= along.1 && b <= across {
                let h = hm.at(r, col);
                if h.is_finite() {
                    floor = floor.max(h as f64);
                }
            }
        }
    }
    floor
}

/// The fingertips' height for a grasp at `surface_z` (world m): `depth_below_surface_m` under
/// it, never closer to the table than `table_clearance_m`.
pub fn plain_tip_z(
    surface_z: f64,
    depth_below_surface_m: f64,
    table_z: f64,
    table_clearance_m: f64,
) -> f64 {
    (surface_z - depth_below_surface_m).max(table_z + table_clearance_m)
}

/// `plain` raised to `finger_clearance_m` over the fingers' floor (world z of the highest cell
/// under them); `plain` as it is when `finger_clearance_m` is negative (no check).
pub fn clear_tip_z(plain: f64, fingers_floor_z: f64, finger_clearance_m: f64) -> f64 {
    if finger_clearance_m < 0.0 {
        plain
    } else {
        plain.max(fingers_floor_z + finger_clearance_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fingers() -> OpenFingers {
        OpenFingers {
            open_width_m: 0.085,
            thickness_m: 0.012,
            width_m: 0.022,
        }
    }

    /// A heightmap with a `h` m tall box over world x in [x0, x1], y in [y0, y1].
    fn with_box(x0: f64, x1: f64, y0: f64, y1: f64, h: f32) -> Heightmap {
        let mut hm = Heightmap::empty_default();
        for r in 0..hm.rows {
            for c in 0..hm.cols {
                let (x, y) = ipc_types::pixel_to_world(&hm.workspace, hm.cell_m, r, c);
                if (x0..=x1).contains(&x) && (y0..=y1).contains(&y) {
                    hm.depth[r * hm.cols + c] = h;
                }
            }
        }
        hm
    }

    #[test]
    fn a_block_between_the_fingers_is_not_under_them() {
        // A 5 cm cube centred on the tool point: the pads open 8.5 cm around it.
        let hm = with_box(0.475, 0.525, -0.025, 0.025, 0.05);
        for yaw in [0.0, 0.7, std::f64::consts::FRAC_PI_2, 2.5] {
            assert_eq!(
                fingers().floor_height_m(&hm, 0.5, 0.0, yaw),
                0.0,
                "yaw {yaw}"
            );
        }
    }

    #[test]
    fn a_neighbour_under_one_finger_sets_the_floor() {
        // A block whose near face is 5 cm from the tool point along +x: under the finger at
        // yaw 0 (pads at ±4.25 cm, fingers to ±5.65 cm), beside it at yaw π/2.
        let hm = with_box(0.55, 0.60, -0.02, 0.02, 0.04);
        let f = fingers();
        assert!((f.floor_height_m(&hm, 0.5, 0.0, 0.0) - 0.04).abs() < 1e-6);
        assert!((f.floor_height_m(&hm, 0.5, 0.0, std::f64::consts::PI) - 0.04).abs() < 1e-6);
        assert_eq!(
            f.floor_height_m(&hm, 0.5, 0.0, std::f64::consts::FRAC_PI_2),
            0.0
        );
        // Moved 2 cm further out it clears the finger (5.65 cm + the 2 mm margin < 7 cm).
        let far = with_box(0.57, 0.62, -0.02, 0.02, 0.04);
        assert_eq!(f.floor_height_m(&far, 0.5, 0.0, 0.0), 0.0);
    }

    #[test]
    fn the_palm_sees_what_stands_between_the_fingers_and_beside_them_within_its_footprint() {
        let palm = Palm {
            length_m: 0.12,
            width_m: 0.06,
            above_tips_m: 0.055,
        };
        // A 5 cm cube under the tool point: between the fingers, so under the palm.
        let cube = with_box(0.475, 0.525, -0.025, 0.025, 0.05);
        assert!((palm.floor_height_m(&cube, 0.5, 0.0, 0.0) - 0.05).abs() < 1e-6);
        assert_eq!(fingers().floor_height_m(&cube, 0.5, 0.0, 0.0), 0.0);
        // A tall block 5 cm out along the closing axis is under the palm's 6 cm half-length;
        // turned across (yaw π/2) the palm's 3 cm half-width misses it.
        let tall = with_box(0.545, 0.56, -0.01, 0.01, 0.12);
        assert!((palm.floor_height_m(&tall, 0.5, 0.0, 0.0) - 0.12).abs() < 1e-6);
        assert_eq!(
            palm.floor_height_m(&tall, 0.5, 0.0, std::f64::consts::FRAC_PI_2),
            0.0
        );
        let from = Palm::from_config(&ipc_types::config::RobotConfig::default());
        assert_eq!((from.length_m, from.width_m), (0.12, 0.06));
        assert!((from.above_tips_m - 0.055).abs() < 1e-12);
    }

    #[test]
    fn a_footprint_off_the_heightmap_reads_what_is_on_it() {
        let hm = with_box(0.30, 0.34, -0.224, 0.224, 0.03);
        // Tool point at the workspace's x edge: one finger off the map, one over the strip.
        let f = fingers();
        assert!((f.floor_height_m(&hm, 0.276 + 0.001, 0.0, 0.0) - 0.03).abs() < 1e-6);
        let mut unknown = Heightmap::empty_default();
        unknown.depth.iter_mut().for_each(|d| *d = f32::NAN);
        assert_eq!(f.floor_height_m(&unknown, 0.5, 0.0, 0.0), 0.0);
    }
}
