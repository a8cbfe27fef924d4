//! Mirror augmentation (`learning.mirror_augmentation`): a grasp replayed on the scene mirrored
//! across the workspace's centre line along x (heightmap rows reversed: y → −y).
//!
//! The physics of a parallel-jaw grasp is the same in the mirrored scene: the workspace, the
//! camera and the arm's base are symmetric about y = 0, every object shape here is its own
//! mirror image, and the gripper closes the same way from either side. A grasp whose fingers
//! close along yaw ψ becomes one along −ψ: rotation `i` becomes `(R − i) mod R` for a span of
//! 180° (ψ and ψ + 180° are the same grasp) or 360°. The label is the one frozen at arrival:
//! reward and max Q(s′) do not change under the mirror.
//!
//! With the rotated views centred on the heightmap, the network sees the view of the original
//! grasp flipped (across its closing axis or along it), so each mirrored update is a new
//! input with a known label, where a rotation of the scene by a multiple of the rotation step
//! would give the same views again.

use crate::HeightmapData;

/// The heightmap with its rows in reverse order (colour and depth).
pub fn mirrored_heightmap(hm: &HeightmapData) -> HeightmapData {
    let (rows, cols) = (hm.rows, hm.cols);
    let mut color = Vec::with_capacity(hm.color.len());
    let mut depth = Vec::with_capacity(hm.depth.len());
    for r in (0..rows).rev() {
        color.extend_from_slice(&hm.color[r * cols * 3..(r + 1) * cols * 3]);
        depth.extend_from_slice(&hm.depth[r * cols..(r + 1) * cols]);
    }
    HeightmapData {
        rows,
        cols,
        color,
        depth,
    }
}

/// The grasp rotation of yaw −ψ_i, for rotations over 180° or 360° (the spans
/// `model.rotation_span_deg` accepts).
pub fn mirrored_rotation(rotation: usize, num_rotations: usize) -> usize {
    (num_rotations - rotation % num_rotations) % num_rotations
}

/// The heightmap row a row lands on.
pub fn mirrored_row(row: usize, rows: usize) -> usize {
    rows - 1 - row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::Rotations;
    use ipc_types::conventions::{closing_axis, rotation_to_yaw};

    fn planes(rows: usize, cols: usize) -> Vec<f32> {
        (0..2 * rows * cols)
            .map(|i| ((i * 7919 % 1013) as f32) * 1e-3)
            .collect()
    }

    /// Rows (flip_rows) or columns reversed, of one `rows × cols` plane.
    fn flipped(v: &[f32], rows: usize, cols: usize, flip_rows: bool) -> Vec<f32> {
        let mut out = vec![0f32; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let (sr, sc) = if flip_rows {
                    (rows - 1 - r, c)
                } else {
                    (r, cols - 1 - c)
                };
                out[r * cols + c] = v[sr * cols + sc];
            }
        }
        out
    }

    #[test]
    fn a_mirrored_grasp_closes_along_the_mirrored_axis() {
        for (n, span) in [(16, 180.0), (16, 360.0), (8, 180.0)] {
            for i in 0..n {
                let m = mirrored_rotation(i, n);
                assert_eq!(mirrored_rotation(m, n), i, "an involution");
                let (x, y) = closing_axis(rotation_to_yaw(i, n, span));
                let (mx, my) = closing_axis(rotation_to_yaw(m, n, span));
                // y → −y; a parallel-jaw axis has no direction when the span is 180°.
                let same = (mx - x).abs() < 1e-9 && (my + y).abs() < 1e-9;
                let reversed = (mx + x).abs() < 1e-9 && (my - y).abs() < 1e-9;
                assert!(
                    same || (span == 180.0 && reversed),
                    "rotation {i} of {n} over {span}°"
                );
            }
        }
    }

    #[test]
    fn the_mirrored_grasp_is_scored_on_the_flipped_view_of_the_original_at_the_flipped_pixel() {
        // What the network sees for the mirrored grasp is the original grasp's rotated view
        // flipped, and the mirrored pixel reads the flipped view where the original reads
        // the original: so a mirrored update trains the network's score of the original
        // grasp on a mirrored input.
        let (rows, cols) = (24, 20);
        for padded in [false, true] {
            let rot = match padded {
                true => Rotations::padded(16, 180.0, rows, cols),
                false => Rotations::new(16, 180.0, rows, cols),
            };
            let (vr, vc) = (rot.view_rows, rot.view_cols);
            let p = planes(rows, cols);
            let hm_of = |p: &[f32]| HeightmapData {
                rows,
                cols,
                color: vec![0; rows * cols * 3],
                depth: p[..rows * cols].to_vec(),
            };
            let m = mirrored_heightmap(&hm_of(&p));
            assert_eq!(m.depth, flipped(&p[..rows * cols], rows, cols, true));
            for i in 0..16 {
                let mi = mirrored_rotation(i, 16);
                // Rotation 0 mirrors onto itself: the view flips across the closing axis;
                // the others onto ψ' = 180° − ψ: the view flips along it.
                let flip_rows = i == 0;
                let (mut view, mut mview) = (vec![0f32; vr * vc], vec![0f32; vr * vc]);
                rot.rotate_input(i, &p, 1, &[0.0], &mut view);
                rot.rotate_input(mi, &m.depth, 1, &[0.0], &mut mview);
                let want = flipped(&view, vr, vc, flip_rows);
                for (k, (a, b)) in mview.iter().zip(&want).enumerate() {
                    assert!(
                        (a - b).abs() < 1e-4,
                        "padded {padded} rotation {i} view cell {k}: {a} against {b}"
                    );
                }
                for (r, c) in [(0, 0), (3, 17), (12, 9), (rows - 1, cols - 1)] {
                    let a = rot.taps_for_pixel(i, r, c);
                    let b = rot.taps_for_pixel(mi, mirrored_row(r, rows), c);
                    assert_eq!(a.is_some(), b.is_some(), "rotation {i} pixel ({r}, {c})");
                    let (Some(a), Some(b)) = (a, b) else { continue };
                    // The same bilinear value on the flipped view as on the original.
                    let value = |taps: [(usize, f32); 4], v: &[f32]| -> f32 {
                        taps.iter().map(|&(k, w)| w * v[k]).sum()
                    };
                    let (va, vb) = (value(a, &view), value(b, &want));
                    assert!(
                        (va - vb).abs() < 1e-4,
                        "rotation {i} pixel ({r}, {c}): {va} against {vb}"
                    );
                }
            }
        }
    }
}
