//! im2col and col2im for the convolution op ([`crate::conv`]): the layout of one
//! convolution ([`Geometry`]) and the copies between an image `(C, H, W)` and its im2col matrix
//! `(C·k·k, OH·OW)`, a band of output rows at a time. A row of the matrix is a shifted copy of
//! an input row; the common shapes have their own paths (one copy per band for stride-1
//! same-width kernels, phase-split rows for strided ones, the stem's tiled patches), each
//! tested against the general row-by-row copy.

use std::ops::Range;

use candle_core::Result;

/// Geometry of one convolution (square kernel, equal stride and padding on both axes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Geometry {
    pub(crate) batch: usize,
    pub(crate) c_in: usize,
    pub(crate) h: usize,
    pub(crate) w: usize,
    pub(crate) c_out: usize,
    pub(crate) k: usize,
    pub(crate) stride: usize,
    pub(crate) pad: usize,
}

impl Geometry {
    pub(crate) fn out_h(&self) -> usize {
        (self.h + 2 * self.pad - self.k) / self.stride + 1
    }
    pub(crate) fn out_w(&self) -> usize {
        (self.w + 2 * self.pad - self.k) / self.stride + 1
    }
    /// Rows of the im2col matrix (`C_in·k·k`).
    pub(crate) fn col_rows(&self) -> usize {
        self.c_in * self.k * self.k
    }
    pub(crate) fn out_pixels(&self) -> usize {
        self.out_h() * self.out_w()
    }

    pub(crate) fn new(x: &[usize], w: &[usize], stride: usize, pad: usize) -> Result<Self> {
        let (&[batch, c_in, h, wd], &[c_out, wc_in, kh, kw]) = (x, w) else {
            candle_core::bail!("conv2d: expected (B,C,H,W) and (O,C,k,k), got {x:?} and {w:?}");
        };
        if wc_in != c_in || kh != kw || stride == 0 || h + 2 * pad < kh || wd + 2 * pad < kw {
            candle_core::bail!(
                "conv2d: input {x:?} does not fit kernel {w:?} (stride {stride}, padding {pad})"
            );
        }
        Ok(Self {
            batch,
            c_in,
            h,
            w: wd,
            c_out,
            k: kh,
            stride,
            pad,
        })
    }
}

/// im2col of one image `(C, H, W)` into `col` `(C·k·k, OH·OW)`.
pub(crate) fn im2col(g: &Geometry, x: &[f32], col: &mut [f32]) {
    im2col_rows(g, x, col, 0..g.out_h());
}

/// im2col of the output rows `rows` of one image into `col` `(C·k·k, rows·OW)`.
pub(crate) fn im2col_rows(g: &Geometry, x: &[f32], col: &mut [f32], rows: Range<usize>) {
    if g.stride == g.k && g.pad == 0 {
        return patches_rows(g, x, col, rows);
    }
    if g.stride == 1 && g.out_w() == g.w && g.pad < g.w {
        return same_rows(g, x, col, rows);
    }
    if g.stride > 1 {
        return strided_rows(g, x, col, rows);
    }
    im2col_rows_by_row(g, x, col, rows)
}

/// [`im2col_rows`] of a strided convolution (the light network's 3×3/2, densenet's 7×7/2 stem):
/// each input row is split once into its `stride` phases (every stride-th value), and each
/// kernel column's output row is then one contiguous copy out of a phase, where a strided
/// gather per kernel column read the row `k` times element by element.
fn strided_rows(g: &Geometry, x: &[f32], col: &mut [f32], rows: Range<usize>) {
    let (ow, s) = (g.out_w(), g.stride);
    let band = rows.len() * ow;
    let phase_len = g.w.div_ceil(s);
    let mut phases = vec![0f32; s * phase_len];
    for c in 0..g.c_in {
        let plane = &x[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..g.k {
            let first_row = ((c * g.k + ky) * g.k) * band;
            for (i, oy) in rows.clone().enumerate() {
                let iy = (oy * s + ky) as isize - g.pad as isize;
                let dst_row = |kx: usize| first_row + kx * band + i * ow;
                if iy < 0 || iy >= g.h as isize {
                    for kx in 0..g.k {
                        col[dst_row(kx)..][..ow].fill(0.0);
                    }
                    continue;
                }
                let src = &plane[iy as usize * g.w..][..g.w];
                for (p, phase) in phases.chunks_exact_mut(phase_len).enumerate() {
                    for (d, v) in phase.iter_mut().zip(src.iter().skip(p).step_by(s)) {
                        *d = *v;
                    }
                }
                for kx in 0..g.k {
                    let dst = &mut col[dst_row(kx)..][..ow];
                    let (first, last, start) = row_span(g.w, ow, kx, s, g.pad);
                    dst[..first].fill(0.0);
                    dst[last..].fill(0.0);
                    if first < last {
                        let phase = &phases[(start % s) * phase_len + start / s..];
                        dst[first..last].copy_from_slice(&phase[..last - first]);
                    }
                }
            }
        }
    }
}

/// [`im2col_rows`] one output row at a time: the general case.
fn im2col_rows_by_row(g: &Geometry, x: &[f32], col: &mut [f32], rows: Range<usize>) {
    let ow = g.out_w();
    let band = rows.len() * ow;
    for c in 0..g.c_in {
        let plane = &x[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = ((c * g.k + ky) * g.k + kx) * band;
                for (i, oy) in rows.clone().enumerate() {
                    let dst = &mut col[row + i * ow..row + (i + 1) * ow];
                    let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                    if iy < 0 || iy >= g.h as isize {
                        dst.fill(0.0);
                        continue;
                    }
                    let src = &plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    copy_row(dst, src, kx, g.stride, g.pad);
                }
            }
        }
    }
}

/// [`im2col_rows`] of a stride-1 convolution that keeps the width (k = 2·pad + 1, the 3×3
/// blocks): an im2col row's band is the input's rows shifted by `kx − pad` elements, so it is
/// one copy of consecutive input rows, then the `|kx − pad|` cells at each row's edge that
/// read across into the neighbouring row are zeroed. One copy per (channel, ky, kx) where
/// copying row by row made a call per output row: for 28-pixel rows that was most of im2col.
fn same_rows(g: &Geometry, x: &[f32], col: &mut [f32], rows: Range<usize>) {
    let w = g.w;
    let band = rows.len() * w;
    for c in 0..g.c_in {
        let plane = &x[c * g.h * w..(c + 1) * g.h * w];
        for ky in 0..g.k {
            // The band's rows whose input row oy + ky − pad is inside the image: those with
            // pad − ky ≤ oy < h + pad − ky (stride 1: consecutive), as band indices i0..i1.
            let first_oy = (g.pad.saturating_sub(ky)).clamp(rows.start, rows.end);
            let end_oy = (g.h + g.pad).saturating_sub(ky).clamp(first_oy, rows.end);
            let (i0, i1) = (first_oy - rows.start, end_oy - rows.start);
            for kx in 0..g.k {
                let dst = &mut col[((c * g.k + ky) * g.k + kx) * band..][..band];
                dst[..i0 * w].fill(0.0);
                dst[i1 * w..].fill(0.0);
                if i0 == i1 {
                    continue;
                }
                let seg = &mut dst[i0 * w..i1 * w];
                let shift = kx as isize - g.pad as isize;
                // seg[d] = plane[base + d], where that is inside the plane.
                let first_iy = first_oy + ky - g.pad;
                let base = (first_iy * w) as isize + shift;
                let lo = (-base).clamp(0, seg.len() as isize) as usize;
                let hi =
                    (plane.len() as isize - base).clamp(lo as isize, seg.len() as isize) as usize;
                seg[..lo].fill(0.0);
                seg[hi..].fill(0.0);
                let from = (base + lo as isize) as usize;
                seg[lo..hi].copy_from_slice(&plane[from..from + (hi - lo)]);
                // The cells that read across a row's edge are the padding.
                // (Element by element: `fill` of one or two cells is a memset call.)
                let edge = shift.unsigned_abs();
                let cells = match shift < 0 {
                    true => 0..edge,
                    false => w - edge..w,
                };
                for row in seg.chunks_exact_mut(w) {
                    for cell in cells.clone() {
                        row[cell] = 0.0;
                    }
                }
            }
        }
    }
}

/// [`im2col_rows`] of a convolution whose kernel tiles the input (stride = k, no padding: the
/// stem's 4×4 patches): each im2col row is written in order, reading every k-th value of an
/// input row (which stays in L1 for its k reads); scattering each patch to its k rows instead
/// spent most of the stem's im2col on index arithmetic and bounds checks.
fn patches_rows(g: &Geometry, x: &[f32], col: &mut [f32], rows: Range<usize>) {
    let (ow, k) = (g.out_w(), g.k);
    let band = rows.len() * ow;
    for c in 0..g.c_in {
        let plane = &x[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..k {
            let dst = &mut col[((c * k + ky) * k) * band..][..k * band];
            if k == 4 {
                // The stem's 4×4: each input row read once, its four phases dealt out.
                let (d0, rest) = dst.split_at_mut(band);
                let (d1, rest) = rest.split_at_mut(band);
                let (d2, d3) = rest.split_at_mut(band);
                let bands = d0.chunks_exact_mut(ow).zip(d1.chunks_exact_mut(ow));
                let bands = bands.zip(d2.chunks_exact_mut(ow).zip(d3.chunks_exact_mut(ow)));
                for (((r0, r1), (r2, r3)), oy) in bands.zip(rows.clone()) {
                    let src = &plane[(oy * k + ky) * g.w..][..ow * k];
                    let outs = r0.iter_mut().zip(r1.iter_mut()).zip(r2.iter_mut().zip(r3));
                    for (((a, b), (c, d)), p) in outs.zip(src.chunks_exact(4)) {
                        (*a, *b, *c, *d) = (p[0], p[1], p[2], p[3]);
                    }
                }
                continue;
            }
            for (kx, dst) in dst.chunks_exact_mut(band).enumerate() {
                for (d, oy) in dst.chunks_exact_mut(ow).zip(rows.clone()) {
                    let src = &plane[(oy * k + ky) * g.w..][..ow * k];
                    for (v, patch) in d.iter_mut().zip(src.chunks_exact(k)) {
                        *v = patch[kx];
                    }
                }
            }
        }
    }
}

/// `dst[ox] = src[ox·stride + kx − pad]`, zero outside `src`.
fn copy_row(dst: &mut [f32], src: &[f32], kx: usize, stride: usize, pad: usize) {
    let (first, last, start) = row_span(src.len(), dst.len(), kx, stride, pad);
    dst[..first].fill(0.0);
    dst[last..].fill(0.0);
    if first == last {
        return;
    }
    if stride == 1 {
        dst[first..last].copy_from_slice(&src[start..start + (last - first)]);
    } else {
        let taps = src[start..].iter().step_by(stride);
        dst[first..last]
            .iter_mut()
            .zip(taps)
            .for_each(|(d, s)| *d = *s);
    }
}

/// The inverse of [`copy_row`]: `dst[ox·stride + kx − pad] += src[ox]` where that is inside
/// `dst`.
fn add_row(dst: &mut [f32], src: &[f32], kx: usize, stride: usize, pad: usize) {
    let (first, last, start) = row_span(dst.len(), src.len(), kx, stride, pad);
    if first == last {
        return;
    }
    if stride == 1 {
        let d = &mut dst[start..start + (last - first)];
        d.iter_mut()
            .zip(&src[first..last])
            .for_each(|(a, b)| *a += b);
    } else {
        let taps = dst[start..].iter_mut().step_by(stride);
        taps.zip(&src[first..last]).for_each(|(d, v)| *d += v);
    }
}

/// For a row of `w` input columns and `ow` output columns at kernel column `kx`: the first
/// and one-past-last output column whose input column is inside the row, and that first
/// input column.
fn row_span(w: usize, ow: usize, kx: usize, stride: usize, pad: usize) -> (usize, usize, usize) {
    let first = (pad as isize - kx as isize).max(0) as usize;
    let first = first.div_ceil(stride).min(ow);
    let end = (w as isize + pad as isize - kx as isize).max(0) as usize;
    let last = end.div_ceil(stride).clamp(first, ow);
    let start = ((first * stride + kx) as isize - pad as isize).max(0) as usize;
    (first, last, start)
}

/// col2im: adds `col` `(C·k·k, OH·OW)` back into one image gradient `(C, H, W)`.
pub(crate) fn col2im(g: &Geometry, col: &[f32], dx: &mut [f32]) {
    col2im_rows(g, col, dx, 0..g.out_h());
}

/// col2im of the output rows `rows`: adds `col` `(C·k·k, rows·OW)` into `dx` `(C, H, W)`.
pub(crate) fn col2im_rows(g: &Geometry, col: &[f32], dx: &mut [f32], rows: Range<usize>) {
    let ow = g.out_w();
    let band = rows.len() * ow;
    for c in 0..g.c_in {
        let plane = &mut dx[c * g.h * g.w..(c + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = ((c * g.k + ky) * g.k + kx) * band;
                for (i, oy) in rows.clone().enumerate() {
                    let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                    if iy < 0 || iy >= g.h as isize {
                        continue;
                    }
                    let src = &col[row + i * ow..row + (i + 1) * ow];
                    let dst = &mut plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    add_row(dst, src, kx, g.stride, g.pad);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A convolution's im2col (whatever path it takes) against the general row-by-row copy, on
    /// the whole image and on first, last, single and trailing bands of output rows; unwritten
    /// cells would stay NaN and fail the comparison.
    fn assert_im2col_matches_row_by_row(
        c: usize,
        h: usize,
        w: usize,
        k: usize,
        stride: usize,
        pad: usize,
    ) {
        let g = Geometry::new(&[1, c, h, w], &[1, c, k, k], stride, pad).unwrap();
        let x: Vec<f32> = (0..c * h * w).map(|i| i as f32 + 1.0).collect();
        let oh = g.out_h();
        for rows in [0..oh, 0..1, oh - 1..oh, 1..oh, 1..oh.min(4)] {
            let n = g.col_rows() * rows.len() * g.out_w();
            let (mut fast, mut slow) = (vec![f32::NAN; n], vec![f32::NAN; n]);
            im2col_rows(&g, &x, &mut fast, rows.clone());
            im2col_rows_by_row(&g, &x, &mut slow, rows.clone());
            assert_eq!(fast, slow, "{g:?} rows {rows:?}");
        }
    }

    #[test]
    fn same_width_im2col_matches_the_row_by_row_copy_on_every_band() {
        // Stride 1 and k = 2·pad + 1: the single-copy path (a width of 1 with padding 1 takes
        // the general one).
        for (c, h, w, k, pad) in [
            (3, 7, 5, 3, 1),
            (2, 9, 6, 5, 2),
            (2, 4, 4, 1, 0),
            (1, 3, 1, 3, 1),
        ] {
            assert_im2col_matches_row_by_row(c, h, w, k, 1, pad);
        }
    }

    #[test]
    fn tiled_im2col_matches_the_row_by_row_copy_on_every_band() {
        // Stride = k, no padding (the stem's patches, k = 4 its own path); widths that leave a
        // remainder column unread.
        for (c, h, w, k) in [(4, 16, 18, 4), (2, 8, 9, 4), (3, 9, 7, 3), (2, 6, 6, 2)] {
            assert_im2col_matches_row_by_row(c, h, w, k, k, 0);
        }
    }

    #[test]
    fn strided_im2col_matches_the_row_by_row_copy_on_every_band() {
        // Strides 2 and 3 with padding, odd and even widths: densenet's 7×7/2 stem, the
        // light network's 3×3/2, and shapes that leave the last phase short.
        for (c, h, w, k, stride, pad) in [
            (2, 15, 14, 7, 2, 3),
            (3, 9, 9, 3, 2, 1),
            (2, 10, 11, 3, 3, 1),
            (1, 6, 5, 5, 2, 2),
        ] {
            assert_im2col_matches_row_by_row(c, h, w, k, stride, pad);
        }
    }
}
