//! The conventions every crate shares, as tested functions: no crate writes its own.
//!
//! * Heightmap rows run along world y, columns along world x. Row 0 is at `y_min`, column 0
//!   at `x_min`; a cell's world coordinate is its centre.
//! * Rotation index `i` of `R` over a span `S` (180° by default, 360° for parity with VPG)
//!   means a gripper yaw of `i · S / R` rad.
//! * At yaw 0 the fingers close along the world x axis (the jaw opening lies along x); a
//!   positive yaw turns the gripper counter-clockwise seen from above (right-handed about +z).
//! * The camera pose is a 4 × 4 camera-to-world homogeneous matrix, row-major, in metres.

use crate::messages::WorkspaceBounds;

/// Heightmap side in cells: 0.448 m at 2 mm.
pub const HEIGHTMAP_SIZE: usize = 224;
/// Heightmap cell edge (m).
pub const HEIGHTMAP_CELL_M: f64 = 0.002;
/// Number of UR5 joints.
pub const NUM_JOINTS: usize = 6;

impl WorkspaceBounds {
    /// The shipped pick workspace: x ∈ [0.276, 0.724] m, y ∈ [−0.224, 0.224] m, z ∈ [−0.01, 0.4] m.
    pub const DEFAULT: WorkspaceBounds = WorkspaceBounds {
        x_min_m: 0.276,
        x_max_m: 0.724,
        y_min_m: -0.224,
        y_max_m: 0.224,
        z_min_m: -0.01,
        z_max_m: 0.4,
    };

    /// Columns of a heightmap with cells of `cell_m`.
    pub fn cols(&self, cell_m: f64) -> usize {
        ((self.x_max_m - self.x_min_m) / cell_m).round() as usize
    }

    /// Rows of a heightmap with cells of `cell_m`.
    pub fn rows(&self, cell_m: f64) -> usize {
        ((self.y_max_m - self.y_min_m) / cell_m).round() as usize
    }

    /// Whether a world point lies inside the x–y square (z ignored).
    pub fn contains_xy(&self, x_m: f64, y_m: f64) -> bool {
        x_m >= self.x_min_m && x_m < self.x_max_m && y_m >= self.y_min_m && y_m < self.y_max_m
    }
}

/// The centre (x, y) in metres of heightmap cell (row, col).
pub fn pixel_to_world(ws: &WorkspaceBounds, cell_m: f64, row: usize, col: usize) -> (f64, f64) {
    (
        ws.x_min_m + (col as f64 + 0.5) * cell_m,
        ws.y_min_m + (row as f64 + 0.5) * cell_m,
    )
}

/// The heightmap cell (row, col) holding world point (x, y), or `None` outside the workspace.
pub fn world_to_pixel(
    ws: &WorkspaceBounds,
    cell_m: f64,
    x_m: f64,
    y_m: f64,
) -> Option<(usize, usize)> {
    if !x_m.is_finite() || !y_m.is_finite() || !ws.contains_xy(x_m, y_m) {
        return None;
    }
    let col = ((x_m - ws.x_min_m) / cell_m).floor() as usize;
    let row = ((y_m - ws.y_min_m) / cell_m).floor() as usize;
    let (rows, cols) = (ws.rows(cell_m), ws.cols(cell_m));
    (row < rows && col < cols).then_some((row, col))
}

/// Gripper yaw (rad) of rotation index `index` out of `num_rotations` covering `span_deg`.
pub fn rotation_to_yaw(index: usize, num_rotations: usize, span_deg: f64) -> f64 {
    index as f64 * span_deg.to_radians() / num_rotations as f64
}

/// The nearest rotation index for a yaw (rad), wrapping over the span.
pub fn yaw_to_rotation(yaw_rad: f64, num_rotations: usize, span_deg: f64) -> usize {
    let span = span_deg.to_radians();
    let step = span / num_rotations as f64;
    let wrapped = yaw_rad.rem_euclid(span);
    ((wrapped / step).round() as usize) % num_rotations
}

/// Unit vector (x, y) along which the fingers close at a yaw (rad).
pub fn closing_axis(yaw_rad: f64) -> (f64, f64) {
    (yaw_rad.cos(), yaw_rad.sin())
}

/// A 4 × 4 row-major camera-to-world matrix applied to a point in the camera optical frame.
pub fn transform_point(camera_to_world: &[f64; 16], p: [f64; 3]) -> [f64; 3] {
    let m = camera_to_world;
    [
        m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
        m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
        m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11],
    ]
}

/// A camera-to-world pose (row-major 4 × 4) for a camera at `eye` looking at `target`, with the
/// image's "up" (−y optical) as close to `up` as possible. Optical frame: z forward, x right, y down.
pub fn look_at(eye: [f64; 3], target: [f64; 3], up: [f64; 3]) -> [f64; 16] {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let norm = |a: [f64; 3]| {
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        [a[0] / n, a[1] / n, a[2] / n]
    };
    let z = norm(sub(target, eye));
    let x = norm(cross(z, up));
    let y = cross(z, x);
    [
        x[0], y[0], z[0], eye[0], //
        x[1], y[1], z[1], eye[1], //
        x[2], y[2], z[2], eye[2], //
        0.0, 0.0, 0.0, 1.0,
    ]
}

/// The world point seen at image pixel (u right, v down) with optical-axis depth `depth_m`
/// (the frame's depth convention) through a pinhole camera at `camera_to_world`.
pub fn image_to_world(
    camera_to_world: &[f64; 16],
    intrinsics_px: [f64; 4],
    u: f64,
    v: f64,
    depth_m: f64,
) -> [f64; 3] {
    let [fx, fy, cx, cy] = intrinsics_px;
    let p_cam = [(u - cx) / fx * depth_m, (v - cy) / fy * depth_m, depth_m];
    transform_point(camera_to_world, p_cam)
}

/// The image pixel (u right, v down) a world point projects to through a pinhole camera at
/// `camera_to_world` (rotation orthonormal), or `None` behind the camera.
pub fn world_to_image(
    camera_to_world: &[f64; 16],
    intrinsics_px: [f64; 4],
    p_world_m: [f64; 3],
) -> Option<(f64, f64)> {
    let m = camera_to_world;
    let d = [
        p_world_m[0] - m[3],
        p_world_m[1] - m[7],
        p_world_m[2] - m[11],
    ];
    // Rᵀ·d: the optical-frame coordinates.
    let cam: [f64; 3] = std::array::from_fn(|i| m[i] * d[0] + m[4 + i] * d[1] + m[8 + i] * d[2]);
    if cam[2] <= 1e-9 {
        return None;
    }
    let [fx, fy, cx, cy] = intrinsics_px;
    Some((fx * cam[0] / cam[2] + cx, fy * cam[1] / cam[2] + cy))
}

/// Whether every entry of a pose is finite and its last row is (0, 0, 0, 1).
pub fn pose_is_valid(camera_to_world: &[f64; 16]) -> bool {
    camera_to_world.iter().all(|v| v.is_finite()) && camera_to_world[12..16] == [0.0, 0.0, 0.0, 1.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    const WS: WorkspaceBounds = WorkspaceBounds::DEFAULT;

    #[test]
    fn world_to_image_inverts_image_to_world() {
        let pose = look_at([0.5, 0.0, 0.7], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let k = [450.0, 450.0, 320.0, 240.0];
        for (u, v, z) in [(320.0, 240.0, 0.7), (10.0, 470.0, 0.65), (600.0, 33.0, 0.5)] {
            let world = image_to_world(&pose, k, u, v, z);
            let (u2, v2) = world_to_image(&pose, k, world).unwrap();
            assert!((u2 - u).abs() < 1e-9 && (v2 - v).abs() < 1e-9, "{u2} {v2}");
        }
        // The camera looks down: a point above it is behind it.
        assert_eq!(world_to_image(&pose, k, [0.5, 0.0, 1.0]), None);
    }

    #[test]
    fn workspace_is_224_cells_square() {
        assert_eq!(WS.rows(HEIGHTMAP_CELL_M), HEIGHTMAP_SIZE);
        assert_eq!(WS.cols(HEIGHTMAP_CELL_M), HEIGHTMAP_SIZE);
    }

    #[test]
    fn row_zero_is_y_min_and_col_zero_is_x_min() {
        let (x, y) = pixel_to_world(&WS, HEIGHTMAP_CELL_M, 0, 0);
        assert!((x - (0.276 + 0.001)).abs() < 1e-12);
        assert!((y - (-0.224 + 0.001)).abs() < 1e-12);
        let (x, y) = pixel_to_world(&WS, HEIGHTMAP_CELL_M, 10, 200);
        assert!(x > 0.5 && y < 0.0, "column grows with x, row with y");
    }

    #[test]
    fn pixel_world_round_trip_every_cell() {
        for row in 0..HEIGHTMAP_SIZE {
            for col in 0..HEIGHTMAP_SIZE {
                let (x, y) = pixel_to_world(&WS, HEIGHTMAP_CELL_M, row, col);
                assert_eq!(
                    world_to_pixel(&WS, HEIGHTMAP_CELL_M, x, y),
                    Some((row, col))
                );
            }
        }
    }

    #[test]
    fn outside_workspace_has_no_pixel() {
        assert_eq!(world_to_pixel(&WS, HEIGHTMAP_CELL_M, 0.2, 0.0), None);
        assert_eq!(world_to_pixel(&WS, HEIGHTMAP_CELL_M, 0.5, 0.3), None);
        assert_eq!(world_to_pixel(&WS, HEIGHTMAP_CELL_M, f64::NAN, 0.0), None);
        assert_eq!(world_to_pixel(&WS, HEIGHTMAP_CELL_M, 0.724, 0.0), None);
    }

    #[test]
    fn rotation_yaw_round_trip_and_wrap() {
        for span in [180.0, 360.0] {
            for i in 0..16 {
                let yaw = rotation_to_yaw(i, 16, span);
                assert_eq!(yaw_to_rotation(yaw, 16, span), i);
                assert_eq!(yaw_to_rotation(yaw + span.to_radians(), 16, span), i);
            }
        }
        assert!((rotation_to_yaw(4, 16, 180.0) - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(yaw_to_rotation(-std::f64::consts::FRAC_PI_4, 16, 180.0), 12);
    }

    #[test]
    fn closing_axis_turns_counter_clockwise() {
        let (x, y) = closing_axis(0.0);
        assert!((x - 1.0).abs() < 1e-12 && y.abs() < 1e-12);
        let (x, y) = closing_axis(std::f64::consts::FRAC_PI_2);
        assert!(x.abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn look_down_camera_maps_optical_axis_to_minus_z() {
        let pose = look_at([0.5, 0.0, 0.7], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(pose_is_valid(&pose));
        let p = transform_point(&pose, [0.0, 0.0, 0.7]);
        assert!((p[0] - 0.5).abs() < 1e-12 && p[1].abs() < 1e-12 && p[2].abs() < 1e-12);
        // Image "up" (−y optical) points along the requested up vector (+x world).
        let up = transform_point(&pose, [0.0, -1.0, 0.0]);
        assert!((up[0] - 1.5).abs() < 1e-12);
        let mut bad = pose;
        bad[3] = f64::INFINITY;
        assert!(!pose_is_valid(&bad));
    }
}
