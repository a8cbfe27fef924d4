//! Rotating heightmaps into the gripper's orientations and Q-maps back.
//!
//! # Convention (pinned; the trained model depends on it)
//! Heightmap pixel (row, col) has image coordinates (x, y) = (col, row), which point along the
//! world x and y axes (`ipc_types::conventions`), so image and world share one handedness and
//! a rotation of the image by +ψ is a counter-clockwise rotation in the world seen from above.
//!
//! The network always grasps with the fingers **closing along the rotated image's columns**
//! (+x of the rotated image). For rotation `i` with yaw `ψ_i = rotation_to_yaw(i, R, span)`:
//! * input: rotated pixel q samples the heightmap at `c + Rot(ψ_i)·(q − c)` (bilinear; outside
//!   → 0), `c` the image centre; a step along the rotated columns is therefore a step along
//!   `closing_axis(ψ_i)` in the world, i.e. rotation `i` scores the grasp whose fingers close
//!   along `ipc_types::conventions::closing_axis(ψ_i)`;
//! * output: Q at heightmap pixel p is the rotated map sampled (bilinear) at
//!   `c + Rot(−ψ_i)·(p − c)`. Pixels whose sample point lies outside the rotated map (the
//!   corners that the rotated 224 × 224 view cuts off) are invalid: [`INVALID_Q`].
//!
//! # Padding
//! With [`Rotations::padded`] the rotated view is larger than the heightmap (its diagonal,
//! rounded up to a multiple of 32) and centred on it, so every heightmap pixel lies inside
//! every rotated view: no action the arm can execute is invisible to the network, and none
//! is executed but never trained. `c` above is then the view's centre on the output side and
//! the heightmap's on the input side. [`Rotations::new`] keeps the unpadded layout of models
//! trained before padding existed.

use ipc_types::conventions::rotation_to_yaw;

use crate::ops::bilinear_taps;

/// Q-value of pixels that a rotation cannot see (outside the rotated view).
pub const INVALID_Q: f32 = f32::NEG_INFINITY;

/// The 4 bilinear taps of one sample point, packed (32 bytes: the sampling tables are
/// streamed once per forward pass, so their size is most of the resampling's cost); a point
/// outside the source grid has `index[0] == u32::MAX`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Taps {
    index: [u32; 4],
    weight: [f32; 4],
}

impl Taps {
    const OUTSIDE: Taps = Taps {
        index: [u32::MAX; 4],
        weight: [0.0; 4],
    };

    fn pack(taps: Option<[(usize, f32); 4]>) -> Taps {
        match taps {
            Some(t) => Taps {
                index: t.map(|(k, _)| k as u32),
                weight: t.map(|(_, w)| w),
            },
            None => Taps::OUTSIDE,
        }
    }

    fn unpack(&self) -> Option<[(usize, f32); 4]> {
        (self.index[0] != u32::MAX)
            .then(|| std::array::from_fn(|j| (self.index[j] as usize, self.weight[j])))
    }

    #[inline]
    fn sample(&self, src: &[f32]) -> f32 {
        let i = self.index;
        let w = self.weight;
        w[0] * src[i[0] as usize]
            + w[1] * src[i[1] as usize]
            + w[2] * src[i[2] as usize]
            + w[3] * src[i[3] as usize]
    }
}

/// Precomputed bilinear sampling maps of every rotation, both ways.
#[derive(Debug, Clone)]
pub struct Rotations {
    pub num_rotations: usize,
    pub span_deg: f64,
    /// Heightmap size.
    pub rows: usize,
    pub cols: usize,
    /// Rotated view size (the network's input and output); the heightmap's without padding.
    pub view_rows: usize,
    pub view_cols: usize,
    /// Per rotation, per rotated pixel: where it samples the heightmap.
    forward: Vec<Vec<Taps>>,
    /// Per rotation, per heightmap pixel: where it samples the rotated map (None: invalid).
    backward: Vec<Vec<Taps>>,
}

/// The centre (row, col) of a `rows × cols` grid.
fn centre(rows: usize, cols: usize) -> (f64, f64) {
    ((rows as f64 - 1.0) / 2.0, (cols as f64 - 1.0) / 2.0)
}

/// Where point (row, col) of a grid centred at `from` lands in a grid centred at `to` after
/// rotating by `yaw` about the centres.
fn rotate_between(from: (f64, f64), to: (f64, f64), r: f64, c: f64, yaw: f64) -> (f64, f64) {
    let (s, co) = yaw.sin_cos();
    let (dx, dy) = (c - from.1, r - from.0);
    (to.0 + s * dx + co * dy, to.1 + co * dx - s * dy)
}

/// Where image point (col, row) lands after rotating by `yaw` about the image centre.
#[cfg(test)]
fn rotate_about_centre(rows: usize, cols: usize, r: f64, c: f64, yaw: f64) -> (f64, f64) {
    let c0 = centre(rows, cols);
    rotate_between(c0, c0, r, c, yaw)
}

/// The padded view side for a heightmap: its diagonal, rounded up to a multiple of 32 (the
/// coarsest backbone stride), so every rotation sees every pixel.
pub fn padded_view_side(rows: usize, cols: usize) -> usize {
    let diag = ((rows * rows + cols * cols) as f64).sqrt().ceil() as usize;
    diag.div_ceil(32) * 32
}

impl Rotations {
    /// Rotated views the size of the heightmap (corners cut off; the pre-padding layout).
    pub fn new(num_rotations: usize, span_deg: f64, rows: usize, cols: usize) -> Self {
        Self::with_view(num_rotations, span_deg, rows, cols, rows, cols)
    }

    /// Rotated views padded to [`padded_view_side`]: every pixel valid for every rotation.
    pub fn padded(num_rotations: usize, span_deg: f64, rows: usize, cols: usize) -> Self {
        let side = padded_view_side(rows, cols);
        Self::with_view(num_rotations, span_deg, rows, cols, side, side)
    }

    pub fn with_view(
        num_rotations: usize,
        span_deg: f64,
        rows: usize,
        cols: usize,
        view_rows: usize,
        view_cols: usize,
    ) -> Self {
        let (hm_c, view_c) = (centre(rows, cols), centre(view_rows, view_cols));
        let mut forward = Vec::with_capacity(num_rotations);
        let mut backward = Vec::with_capacity(num_rotations);
        for i in 0..num_rotations {
            let yaw = rotation_to_yaw(i, num_rotations, span_deg);
            let mut f = Vec::with_capacity(view_rows * view_cols);
            for r in 0..view_rows {
                for c in 0..view_cols {
                    let (sr, sc) = rotate_between(view_c, hm_c, r as f64, c as f64, yaw);
                    f.push(Taps::pack(bilinear_taps(rows, cols, sr, sc)));
                }
            }
            let mut b = Vec::with_capacity(rows * cols);
            for r in 0..rows {
                for c in 0..cols {
                    let (br, bc) = rotate_between(hm_c, view_c, r as f64, c as f64, -yaw);
                    b.push(Taps::pack(bilinear_taps(view_rows, view_cols, br, bc)));
                }
            }
            forward.push(f);
            backward.push(b);
        }
        Self {
            num_rotations,
            span_deg,
            rows,
            cols,
            view_rows,
            view_cols,
            forward,
            backward,
        }
    }

    /// Whether the views are larger than the heightmap.
    pub fn is_padded(&self) -> bool {
        (self.view_rows, self.view_cols) != (self.rows, self.cols)
    }

    pub fn yaw(&self, i: usize) -> f64 {
        rotation_to_yaw(i, self.num_rotations, self.span_deg)
    }

    /// The rotation whose grasp is the same for a parallel-jaw gripper (ψ + 180°), when the
    /// rotations cover 360° with an even count.
    pub fn twin(&self, i: usize) -> Option<usize> {
        (self.span_deg == 360.0 && self.num_rotations.is_multiple_of(2))
            .then(|| (i + self.num_rotations / 2) % self.num_rotations)
    }

    /// Rotates a heightmap of `channels` values per pixel (`pixels`: `rows · cols` pixels,
    /// the channels of each side by side) into rotation `i`, writing `channels` planes of
    /// `view_rows · view_cols` (channel-major, the network's layout) into `out`. Points outside
    /// the heightmap read `fill[channel]`.
    pub fn rotate_input(
        &self,
        i: usize,
        pixels: &[f32],
        channels: usize,
        fill: &[f32],
        out: &mut [f32],
    ) {
        match channels {
            1 => self.rotate_pixels::<1>(i, pixels, fill, out),
            4 => self.rotate_pixels::<4>(i, pixels, fill, out),
            _ => {
                let (n, v) = (self.rows * self.cols, self.view_rows * self.view_cols);
                assert!(pixels.len() >= channels * n && out.len() >= channels * v);
                for (p, taps) in self.forward[i].iter().enumerate() {
                    for ch in 0..channels {
                        out[ch * v + p] = match taps.index[0] {
                            u32::MAX => fill[ch],
                            _ => {
                                let at = |j: usize| pixels[taps.index[j] as usize * channels + ch];
                                let w = taps.weight;
                                w[0] * at(0) + w[1] * at(1) + w[2] * at(2) + w[3] * at(3)
                            }
                        };
                    }
                }
            }
        }
    }

    /// [`Self::rotate_input`] for `C` channels known at compile time: a tap's channels are one
    /// short contiguous read (the planes apart were four cache misses per tap), and each
    /// value is summed in [`Taps::sample`]'s order, so the views are bit-identical to it.
    fn rotate_pixels<const C: usize>(
        &self,
        i: usize,
        pixels: &[f32],
        fill: &[f32],
        out: &mut [f32],
    ) {
        let n = self.rows * self.cols;
        let v = self.view_rows * self.view_cols;
        assert!(pixels.len() >= C * n && out.len() >= C * v && fill.len() >= C);
        let (planes, _) = out.split_at_mut(C * v);
        let planes: [&mut [f32]; C] = {
            let mut rest = planes;
            std::array::from_fn(|_| {
                let (head, tail) = std::mem::take(&mut rest).split_at_mut(v);
                rest = tail;
                head
            })
        };
        let pixel = |k: u32| -> &[f32; C] {
            let at = k as usize * C;
            pixels[at..at + C].try_into().expect("C values")
        };
        for (p, taps) in self.forward[i].iter().enumerate() {
            if taps.index[0] == u32::MAX {
                for ch in 0..C {
                    planes[ch][p] = fill[ch];
                }
                continue;
            }
            let [a, b, c, d] = taps.index.map(pixel);
            let w = taps.weight;
            for ch in 0..C {
                planes[ch][p] = w[0] * a[ch] + w[1] * b[ch] + w[2] * c[ch] + w[3] * d[ch];
            }
        }
    }

    /// Maps a rotated Q-map (`view_rows · view_cols`) of rotation `i` back to the heightmap
    /// frame; invalid → [`INVALID_Q`].
    pub fn unrotate_map(&self, i: usize, rotated: &[f32], out: &mut [f32]) {
        for (d, taps) in out.iter_mut().zip(&self.backward[i]) {
            *d = match taps.index[0] {
                u32::MAX => INVALID_Q,
                _ => taps.sample(rotated),
            };
        }
    }

    /// The bilinear taps into rotated map `i` (indices into its `view_rows · view_cols`) for
    /// heightmap pixel (row, col); `None` if invalid.
    pub fn taps_for_pixel(&self, i: usize, row: usize, col: usize) -> Option<[(usize, f32); 4]> {
        self.backward[i][row * self.cols + col].unpack()
    }

    /// Whether heightmap pixel (row, col) is seen by rotation `i`.
    pub fn is_valid(&self, i: usize, row: usize, col: usize) -> bool {
        self.taps_for_pixel(i, row, col).is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::conventions::closing_axis;

    #[test]
    fn a_step_along_rotated_columns_is_a_step_along_the_closing_axis() {
        for span in [180.0, 360.0] {
            for i in 0..16 {
                let yaw = rotation_to_yaw(i, 16, span);
                let (r0, c0) = rotate_about_centre(224, 224, 100.0, 120.0, yaw);
                let (r1, c1) = rotate_about_centre(224, 224, 100.0, 130.0, yaw);
                let (ax, ay) = closing_axis(yaw);
                // Source points differ by 10 cells along (x, y) = (col, row) = closing axis.
                assert!(((c1 - c0) - 10.0 * ax).abs() < 1e-9, "rotation {i}");
                assert!(((r1 - r0) - 10.0 * ay).abs() < 1e-9, "rotation {i}");
            }
        }
    }

    #[test]
    fn bar_along_world_y_lies_across_the_columns_at_rotation_zero_and_along_them_at_90_degrees() {
        let (rows, cols) = (64, 64);
        let rot = Rotations::new(16, 180.0, rows, cols);
        // A bar 4 cells wide (x) and 40 long (y) at the centre: rows vary along world y.
        let mut depth = vec![0f32; rows * cols];
        for r in 12..52 {
            for c in 30..34 {
                depth[r * cols + c] = 1.0;
            }
        }
        let extent = |img: &[f32]| {
            let (mut rs, mut cs) = (vec![], vec![]);
            for r in 0..rows {
                for c in 0..cols {
                    if img[r * cols + c] > 0.5 {
                        rs.push(r);
                        cs.push(c);
                    }
                }
            }
            let span = |v: &[usize]| v.iter().max().unwrap() - v.iter().min().unwrap();
            (span(&rs), span(&cs))
        };
        let mut out = vec![0f32; rows * cols];
        rot.rotate_input(0, &depth, 1, &[0.0], &mut out);
        let (r_ext, c_ext) = extent(&out);
        assert!(
            r_ext > 30 && c_ext < 6,
            "rotation 0: closing along x crosses the bar"
        );
        // Rotation 8 = 90°: closing along world y, i.e. along the bar.
        rot.rotate_input(8, &depth, 1, &[0.0], &mut out);
        let (r_ext, c_ext) = extent(&out);
        assert!(
            c_ext > 30 && r_ext < 6,
            "rotation 8: the bar lies along the closing direction"
        );
    }

    /// The index of the largest of `(index, value)` pairs.
    fn brightest<'a>(values: impl Iterator<Item = (usize, &'a f32)>) -> usize {
        values.max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0
    }

    /// Asserts that flat index `best` of a map `cols` wide is at most one cell from `(r, c)`.
    fn assert_within_one_cell(best: usize, cols: usize, (r, c): (usize, usize)) {
        let (br, bc) = (best / cols, best % cols);
        assert!(
            br.abs_diff(r) <= 1 && bc.abs_diff(c) <= 1,
            "({r},{c}) came back at ({br},{bc})"
        );
    }

    #[test]
    fn single_bright_pixel_rotated_and_rotated_back_lands_within_one_cell() {
        let (rows, cols) = (224, 224);
        let rot = Rotations::new(16, 180.0, rows, cols);
        for &(r, c) in &[(60usize, 150usize), (112, 112), (170, 40)] {
            let mut img = vec![0f32; rows * cols];
            img[r * cols + c] = 1.0;
            let mut rotated = vec![0f32; rows * cols];
            rot.rotate_input(1, &img, 1, &[0.0], &mut rotated);
            let mut back = vec![0f32; rows * cols];
            rot.unrotate_map(1, &rotated, &mut back);
            let best = brightest(back.iter().enumerate().filter(|(_, v)| v.is_finite()));
            assert_within_one_cell(best, cols, (r, c));
            // And the bright spot really moved in the rotated view (not an identity map).
            let moved = brightest(rotated.iter().enumerate());
            if (r, c) != (112, 112) {
                assert_ne!(moved, r * cols + c);
            }
        }
    }

    #[test]
    fn padded_views_see_every_pixel_and_round_trip_within_one_cell() {
        assert_eq!(padded_view_side(224, 224), 320);
        let rot = Rotations::padded(16, 180.0, 224, 224);
        assert!(rot.is_padded() && !Rotations::new(16, 180.0, 224, 224).is_padded());
        for i in 0..16 {
            for &(r, c) in &[(0, 0), (0, 223), (223, 0), (223, 223), (112, 5)] {
                assert!(rot.is_valid(i, r, c), "rotation {i} pixel ({r},{c})");
            }
        }
        let (rows, cols) = (224, 224);
        let v = rot.view_rows * rot.view_cols;
        for &(r, c) in &[(2usize, 2usize), (221, 221), (3, 200)] {
            let mut img = vec![0f32; rows * cols];
            img[r * cols + c] = 1.0;
            let mut rotated = vec![0f32; v];
            rot.rotate_input(5, &img, 1, &[0.0], &mut rotated);
            let s: f32 = rotated.iter().sum();
            assert!(s > 0.5, "pixel ({r},{c}) near a corner is in the view: {s}");
            let mut back = vec![0f32; rows * cols];
            rot.unrotate_map(5, &rotated, &mut back);
            assert_within_one_cell(brightest(back.iter().enumerate()), cols, (r, c));
        }
        // Rotation 0 of a padded view is the heightmap shifted into the view's centre.
        let mut img = vec![0f32; rows * cols];
        img[10 * cols + 20] = 1.0;
        let mut rotated = vec![0f32; v];
        rot.rotate_input(0, &img, 1, &[0.0], &mut rotated);
        let off = (rot.view_rows - rows) / 2;
        assert!((rotated[(10 + off) * rot.view_cols + 20 + off] - 1.0).abs() < 1e-5);
    }

    #[test]
    fn corners_are_invalid_only_for_oblique_rotations_and_twins_are_half_a_turn() {
        let rot = Rotations::new(16, 180.0, 224, 224);
        assert!(rot.is_valid(0, 0, 0) && rot.is_valid(8, 0, 0));
        assert!(!rot.is_valid(4, 0, 0));
        assert!(rot.is_valid(4, 112, 112));
        assert_eq!(rot.twin(3), None);
        let full = Rotations::new(16, 360.0, 8, 8);
        assert_eq!(full.twin(3), Some(11));
        assert_eq!(full.twin(12), Some(4));
    }

    #[test]
    fn interleaved_channels_rotate_each_as_its_own_plane_bit_for_bit() {
        let (rows, cols) = (30, 23);
        let rot = Rotations::padded(16, 180.0, rows, cols);
        let v = rot.view_rows * rot.view_cols;
        let n = rows * cols;
        let plane = |ch: usize| -> Vec<f32> {
            (0..n)
                .map(|k| ((k * 7 + ch * 13) % 31) as f32 * 0.37 - 4.0)
                .collect()
        };
        let planes: Vec<Vec<f32>> = (0..5).map(plane).collect();
        let fill = [0.5, -1.0, 2.0, 3.0, -0.25];
        for channels in [4, 5] {
            let pixels: Vec<f32> = (0..n)
                .flat_map(|k| planes[..channels].iter().map(move |p| p[k]))
                .collect();
            for i in [0, 3, 11] {
                let mut out = vec![f32::NAN; channels * v];
                rot.rotate_input(i, &pixels, channels, &fill, &mut out);
                for ch in 0..channels {
                    let mut own = vec![f32::NAN; v];
                    rot.rotate_input(i, &planes[ch], 1, &fill[ch..], &mut own);
                    let same = own
                        .iter()
                        .zip(&out[ch * v..(ch + 1) * v])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "{channels} channels, rotation {i}, channel {ch}");
                }
            }
        }
    }
}
