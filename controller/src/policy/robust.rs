//! A greedy choice robust to a few millimetres of position error: each Q-map averaged over a
//! square neighbourhood of every pixel (`controller.greedy_q_smoothing_m`), so the best pixel
//! is one whose neighbours are good too. In the force-limited trainings a greedy grasp 2–6 mm
//! inside an object's edge held 50–80 % of the time and one 12 mm or more inside 90–94 %
//! (README, "Grasps chosen by their neighbourhood"): a single pixel's Q does not see that the
//! fingers miss by a few millimetres. Read from the model's maps alone.

/// Every `rows × cols` map of `maps` replaced by the mean over the cells within
/// `radius_cells` (Chebyshev, clipped at the map's border) of each cell. A window holding a
/// non-finite value is non-finite (NaN): a pixel next to one a rotation cannot see is not
/// chosen either.
pub fn box_mean_maps(maps: &[f32], rows: usize, cols: usize, radius_cells: usize) -> Vec<f32> {
    let n = rows * cols;
    if n == 0 || !maps.len().is_multiple_of(n) {
        return maps.to_vec();
    }
    let mut out = vec![0f32; maps.len()];
    // Summed-area tables (one row and column of zeros in front) of the finite values and of
    // the count of non-finite ones; f64 so that sums over 50 k cells keep f32's precision.
    let stride = cols + 1;
    let mut sum = vec![0f64; (rows + 1) * stride];
    let mut bad = vec![0u32; (rows + 1) * stride];
    for (map, dst) in maps.chunks_exact(n).zip(out.chunks_exact_mut(n)) {
        for r in 0..rows {
            let (mut row_sum, mut row_bad) = (0f64, 0u32);
            for c in 0..cols {
                let v = map[r * cols + c];
                if v.is_finite() {
                    row_sum += v as f64;
                } else {
                    row_bad += 1;
                }
                let k = (r + 1) * stride + c + 1;
                sum[k] = sum[k - stride] + row_sum;
                bad[k] = bad[k - stride] + row_bad;
            }
        }
        for r in 0..rows {
            let (r0, r1) = (
                r.saturating_sub(radius_cells),
                (r + radius_cells + 1).min(rows),
            );
            for c in 0..cols {
                let (c0, c1) = (
                    c.saturating_sub(radius_cells),
                    (c + radius_cells + 1).min(cols),
                );
                let window = |t: &dyn Fn(usize) -> f64| {
                    t(r1 * stride + c1) - t(r0 * stride + c1) - t(r1 * stride + c0)
                        + t(r0 * stride + c0)
                };
                let nonfinite = window(&|k| bad[k] as f64);
                dst[r * cols + c] = if nonfinite > 0.0 {
                    f32::NAN
                } else {
                    let area = ((r1 - r0) * (c1 - c0)) as f64;
                    (window(&|k| sum[k]) / area) as f32
                };
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, cell by cell.
    fn naive(map: &[f32], rows: usize, cols: usize, rad: usize) -> Vec<f32> {
        let mut out = vec![0f32; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let (mut s, mut k, mut bad) = (0f64, 0usize, false);
                for rr in r.saturating_sub(rad)..(r + rad + 1).min(rows) {
                    for cc in c.saturating_sub(rad)..(c + rad + 1).min(cols) {
                        let v = map[rr * cols + cc];
                        bad |= !v.is_finite();
                        s += v as f64;
                        k += 1;
                    }
                }
                out[r * cols + c] = if bad { f32::NAN } else { (s / k as f64) as f32 };
            }
        }
        out
    }

    #[test]
    fn the_box_mean_of_each_map_is_the_mean_over_its_clipped_window() {
        let (rows, cols) = (9, 7);
        let mut maps: Vec<f32> = (0..2 * rows * cols)
            .map(|i| ((i * 37 % 23) as f32 - 11.0) * 0.1)
            .collect();
        maps[rows * cols + 3 * cols + 6] = f32::NAN; // second map, (3, 6)
        for rad in [0, 1, 2, 5] {
            let got = box_mean_maps(&maps, rows, cols, rad);
            for (m, (g, map)) in got
                .chunks(rows * cols)
                .zip(maps.chunks(rows * cols))
                .enumerate()
            {
                let want = naive(map, rows, cols, rad);
                for (i, (a, b)) in g.iter().zip(&want).enumerate() {
                    assert!(
                        (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-6,
                        "map {m} cell {i} radius {rad}: {a} against {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_lone_peak_at_an_edge_loses_to_the_middle_of_a_plateau() {
        // Q high across a 5×5 plateau and highest at a single cell on its border: the raw
        // argmax is the border cell, the robust one the plateau's middle.
        let (rows, cols) = (15, 15);
        let mut map = vec![0f32; rows * cols];
        for r in 5..10 {
            for c in 5..10 {
                map[r * cols + c] = 1.0;
            }
        }
        map[5 * cols + 9] = 1.5;
        let argmax = |m: &[f32]| {
            (0..m.len())
                .max_by(|&a, &b| m[a].total_cmp(&m[b]))
                .map(|i| (i / cols, i % cols))
        };
        assert_eq!(argmax(&map), Some((5, 9)));
        assert_eq!(argmax(&box_mean_maps(&map, rows, cols, 2)), Some((7, 7)));
    }
}
