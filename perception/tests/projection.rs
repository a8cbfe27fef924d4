mod support;

use ipc_types::conventions::pixel_to_world;
use ipc_types::messages::{FrameHeader, FrameLayout, WorkspaceBounds};
use perception::{project, project_naive, Heightmap};
use support::render::{render, tilted_scene, BOX_RGB};

const WS: WorkspaceBounds = WorkspaceBounds::DEFAULT;
const CELL: f64 = 0.002;

fn set_depth(payload: &mut [u8], layout: &FrameLayout, i: usize, d: f32) {
    let at = layout.depth_offset + i * 4;
    payload[at..at + 4].copy_from_slice(&d.to_ne_bytes());
}

/// The fast projection of one frame, and how many of its cells differ from the reference
/// projection's by more than 0.1 mm.
fn fast_and_naive(h: &FrameHeader, payload: &[u8]) -> (Heightmap, usize) {
    let fast = project(h, payload, &WS, CELL).unwrap();
    let naive = project_naive(h, payload, &WS, CELL).unwrap();
    let differ = fast
        .depth
        .iter()
        .zip(&naive.depth)
        .filter(|(a, b)| (**a - **b).abs() > 1e-4)
        .count();
    (fast, differ)
}

#[test]
fn box_height_and_footprint_from_a_tilted_camera() {
    let (h, payload, b) = tilted_scene();
    let map = project(&h, &payload, &WS, CELL).unwrap();
    assert_eq!((map.rows, map.cols), (224, 224));
    let (mut inside, mut outside) = (0, 0);
    for row in 0..map.rows {
        for col in 0..map.cols {
            let (x, y) = pixel_to_world(&WS, CELL, row, col);
            let d = map.depth_at(row, col) as f64;
            if b.footprint_contains(x, y, -CELL) {
                inside += 1;
                assert!(
                    (d - b.size[2]).abs() <= 0.002,
                    "cell ({row},{col}) in the box: {d}"
                );
                let c = &map.color[(row * map.cols + col) * 3..][..3];
                assert_eq!(c, BOX_RGB, "colour of the top face goes with the height");
            } else if !b.footprint_contains(x, y, CELL) {
                outside += 1;
                assert!(d <= 0.002, "cell ({row},{col}) off the box: {d}");
            }
        }
    }
    let footprint_cells = b.size[0] * b.size[1] / (CELL * CELL);
    assert!(
        inside as f64 > 0.7 * footprint_cells,
        "{inside} of {footprint_cells}"
    );
    assert!(outside > 40_000);
}

#[test]
fn occluded_table_behind_the_box_is_empty_and_visible_table_is_zero() {
    let (h, payload, _) = tilted_scene();
    let map = project(&h, &payload, &WS, CELL).unwrap();
    // Camera is at −x, −y of the box: the table just beyond the box (+x, +y) is hidden.
    let empty = map
        .depth
        .iter()
        .zip(map.color.chunks_exact(3))
        .filter(|(_, c)| c == &[0, 0, 0])
        .count();
    assert!(empty > 50, "a shadow of empty cells exists: {empty}");
    assert!(map.depth.iter().all(|d| d.is_finite() && *d >= 0.0));
}

#[test]
fn fast_and_naive_projection_agree() {
    let (h, payload, _) = tilted_scene();
    let (_, differ) = fast_and_naive(&h, &payload);
    // Only points within float rounding of a cell border may bin differently.
    assert!(differ < 50, "{differ} cells differ");
}

#[test]
fn invalid_depth_is_ignored_and_below_table_clips_to_zero() {
    let (h, mut payload, _) = tilted_scene();
    let layout = FrameLayout::new(h.width as usize, h.height as usize);
    let n = layout.width * layout.height;
    for i in 0..n {
        let d = match i % 3 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            _ => 0.0,
        };
        set_depth(&mut payload, &layout, i, d);
    }
    let map = project(&h, &payload, &WS, CELL).unwrap();
    assert!(map.depth.iter().all(|d| *d == 0.0));
    assert!(map.color.iter().all(|c| *c == 0));

    // A straight-down camera seeing a floor 5 mm below the table: inside the volume
    // (z_min = −1 cm) so cells are observed, but the height clips to 0.
    let h2 = support::render::header(
        [0.5, 0.0, 0.6],
        [0.5, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        64,
        48,
        40.0,
    );
    let mut p2 = render(&h2, &[]);
    let l2 = FrameLayout::new(64, 48);
    for i in 0..64 * 48 {
        set_depth(&mut p2, &l2, i, 0.605);
    }
    let map = project(&h2, &p2, &WS, CELL).unwrap();
    assert!(map.depth.iter().all(|d| *d == 0.0));
    assert!(
        map.color.iter().any(|c| *c != 0),
        "observed cells bring colour"
    );
    // Far below the volume: ignored entirely.
    for i in 0..64 * 48 {
        set_depth(&mut p2, &l2, i, 0.7);
    }
    let map = project(&h2, &p2, &WS, CELL).unwrap();
    assert!(map.color.iter().all(|c| *c == 0));
}

#[test]
fn malformed_frames_are_rejected_naming_the_fault() {
    let (h, payload, _) = tilted_scene();
    let mut zero = h;
    zero.width = 0;
    assert!(project(&zero, &payload, &WS, CELL)
        .unwrap_err()
        .to_string()
        .contains("width"));
    let err = project(&h, &payload[..payload.len() - 4], &WS, CELL).unwrap_err();
    assert!(err.to_string().contains("payload length"), "{err}");
    let mut nan = h;
    nan.camera_to_world[3] = f64::NAN;
    let err = project(&nan, &payload, &WS, CELL).unwrap_err();
    assert!(err.to_string().contains("camera_to_world"), "{err}");
}

#[test]
fn any_intrinsics_and_pose_fast_matches_naive_and_finds_the_box() {
    use support::render::{header, BoxShape};
    let b = BoxShape {
        center: [0.45, -0.08],
        size: [0.05, 0.05, 0.03],
        yaw: -0.9,
    };
    // Non-square pixels, off-centre principal point, rolled camera (image up along −y + x).
    let mut h = header(
        [0.62, 0.12, 0.5],
        [0.45, -0.05, 0.0],
        [0.3, -1.0, 0.0],
        320,
        260,
        300.0,
    );
    h.fy = 260.0;
    h.cx = 150.3;
    h.cy = 141.7;
    let payload = render(&h, &[b]);
    let (fast, differ) = fast_and_naive(&h, &payload);
    assert!(differ < 30, "{differ} cells differ");
    let (row, col) = ipc_types::conventions::world_to_pixel(&WS, CELL, 0.45, -0.08).unwrap();
    assert!((fast.depth_at(row, col) as f64 - 0.03).abs() <= 0.002);
}
