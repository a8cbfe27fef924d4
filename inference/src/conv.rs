//! 2-D convolution as a candle custom op: im2col in NCHW and one `gemm` per image, forward and
//! backward, the batch split over the machine's cores.
//!
//! candle 0.11's CPU `conv2d` repacks the input to NHWC with scalar loops on every call and
//! computes the input gradient with a naive transposed-convolution loop; on the light network
//! that made the 3×3 blocks most of a forward pass and most of a training step. Here a row of
//! the im2col matrix is a shifted copy of an input row (a `memcpy` for stride 1), the product
//! goes to `gemm` (the kernel crate under candle's own matmul), and the backward pass is two
//! more products: `dcol = Wᵀ·dY` scattered back (col2im) and `dW = Σ dY·colᵀ`. The copies
//! between images and im2col matrices are `crate::im2col`.
//!
//! [`conv2d`] takes a `candle_nn::Conv2d` so checkpoints and variable names are unchanged.

use std::ops::Range;

use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Layout, Result, Shape, Tensor};
use candle_nn::{BatchNorm, Conv2d};

use crate::im2col::{col2im, col2im_rows, im2col, im2col_rows, Geometry};

/// `dst = (accumulate ? dst : 0) + op(a)·op(b)` for row-major `f32` matrices, where `op(a)` is
/// `m×k` (stored `k×m` when `a_t`) and `op(b)` is `k×n` (stored `n×k` when `b_t`). The slice
/// lengths are checked here, which is what makes the raw-pointer call sound.
#[allow(clippy::too_many_arguments)]
fn matmul(
    dst: &mut [f32],
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    matmul_into(dst, n, a, a_t, b, b_t, m, k, n, accumulate)
}

/// [`matmul`] into rows of `dst` that are `dst_row_stride ≥ n` apart: a band of output columns
/// written in place.
#[allow(clippy::too_many_arguments)]
fn matmul_into(
    dst: &mut [f32],
    dst_row_stride: usize,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    m: usize,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    let ld = dst_row_stride;
    assert!(ld >= n && a.len() >= m * k && b.len() >= k * n);
    assert!(m == 0 || dst.len() >= (m - 1) * ld + n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst.chunks_mut(ld)
                .take(m)
                .for_each(|row| row[..n].fill(0.0));
        }
        return;
    }
    let (a_rs, a_cs) = if a_t {
        (1, m as isize)
    } else {
        (k as isize, 1)
    };
    let (b_rs, b_cs) = if b_t {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    // SAFETY: every index gemm touches is below m·k of `a`, k·n of `b` and (m−1)·ld + n of
    // `dst` for the strides above, and those bounds are asserted; `dst` is borrowed mutably, so
    // it aliases neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            ld as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// The threads of rayon's pool: the machine's cores unless `RAYON_NUM_THREADS` says otherwise.
fn cores() -> usize {
    rayon::current_num_threads().max(1)
}

/// Worker threads for a batch: the machine's cores, never more than the images.
fn workers(batch: usize) -> usize {
    cores().min(batch).max(1)
}

/// Whether one image's work is split by output rows over the cores: when the batch alone
/// would leave cores idle (a training step's single view on a 2-core machine ran on one).
fn banded(g: &Geometry) -> bool {
    let macs = g.c_out * g.col_rows() * g.out_pixels();
    g.batch < cores() && g.out_h() >= 2 * cores() && macs >= MIN_BANDED_MACS
}

/// Below this many multiply-adds per image, waking the pool's threads costs more than the
/// split saves (the light network's 1×1 heads: 0.8 M; its 3×3 convolutions: 3.2–7.2 M).
const MIN_BANDED_MACS: usize = 2_000_000;

/// Output-row bands that split one image over the cores.
fn row_bands(oh: usize) -> Vec<Range<usize>> {
    let per = oh.div_ceil(cores().clamp(1, oh.max(1)));
    (0..oh)
        .step_by(per.max(1))
        .map(|a| a..(a + per).min(oh))
        .collect()
}

/// The columns `rows·OW` of a `(n, OH·OW)` per-channel image, contiguous `(n, rows·OW)`.
fn gather_rows(src: &[f32], n: usize, p: usize, ow: usize, rows: &Range<usize>) -> Vec<f32> {
    let band = rows.len() * ow;
    let mut out = Vec::with_capacity(n * band);
    for c in 0..n {
        out.extend_from_slice(&src[c * p + rows.start * ow..][..band]);
    }
    out
}

/// Runs `f(rows, part)` for every band and its part: the first band on this thread, each
/// other on a thread of its own.
fn for_bands<T: Send>(
    bands: &[Range<usize>],
    parts: &mut [T],
    f: impl Fn(&Range<usize>, &mut T) + Sync,
) {
    // rayon's pool: its threads stay up between calls (a training step makes some 30 of
    // these calls; spawning threads for each showed as kernel time).
    rayon::scope(|s| {
        let mut jobs = bands.iter().zip(parts.iter_mut());
        let first = jobs.next();
        for (rows, part) in jobs {
            let f = &f;
            s.spawn(move |_| f(rows, part));
        }
        if let Some((rows, part)) = first {
            f(rows, part);
        }
    });
}

/// Adds each of `parts` into `dst` (per-thread partial sums).
fn sum_into(dst: &mut [f32], parts: &[Vec<f32>]) {
    for part in parts {
        for (a, b) in dst.iter_mut().zip(part) {
            *a += b;
        }
    }
}

/// Bytes of im2col a band of output rows may take: the band's columns stay in the core's L2
/// cache (512 KiB here) between im2col writing them and gemm reading them, instead of going
/// out to memory and back (a whole image's im2col is 0.9–14 MB on the networks here).
const COL_BAND_BYTES: usize = 256 * 1024;

/// Output rows per im2col band (at least one).
fn rows_per_col_band(g: &Geometry) -> usize {
    (COL_BAND_BYTES / (4 * g.col_rows() * g.out_w()).max(1)).max(1)
}

/// `relu?(W ⋆ x + b)` for the output rows `rows` of one image, into `dst`: its `(O, rows·OW)`
/// values with output channels `dst_row_stride` apart. im2col and gemm take a cache-sized band
/// of rows at a time (`col` is the band's scratch), the bias and ReLU applied while the band's
/// outputs are still in cache.
#[allow(clippy::too_many_arguments)]
fn forward_rows(
    g: &Geometry,
    img: &[f32],
    w: &[f32],
    bias: &[f32],
    relu: bool,
    rows: Range<usize>,
    dst: &mut [f32],
    dst_row_stride: usize,
    col: &mut Vec<f32>,
) {
    let (kk, ow) = (g.col_rows(), g.out_w());
    let per = rows_per_col_band(g);
    for start in rows.clone().step_by(per) {
        let band = start..(start + per).min(rows.end);
        let np = band.len() * ow;
        col.resize(kk * np, 0.0);
        im2col_rows(g, img, col, band.clone());
        let out = &mut dst[(start - rows.start) * ow..];
        matmul_into(
            out,
            dst_row_stride,
            w,
            false,
            col,
            false,
            g.c_out,
            kk,
            np,
            false,
        );
        bias_relu(out, bias, np, dst_row_stride, relu);
    }
}

/// One image's forward over row bands, one thread each: `dst` `(O, OH·OW)`.
fn forward_image_banded(
    g: &Geometry,
    img: &[f32],
    w: &[f32],
    bias: &[f32],
    relu: bool,
    dst: &mut [f32],
) {
    let (p, ow) = (g.out_pixels(), g.out_w());
    let bands = row_bands(g.out_h());
    let mut tiles: Vec<Vec<f32>> = bands
        .iter()
        .map(|r| vec![0f32; g.c_out * r.len() * ow])
        .collect();
    for_bands(&bands, &mut tiles, |rows, tile| {
        let np = rows.len() * ow;
        forward_rows(
            g,
            img,
            w,
            bias,
            relu,
            rows.clone(),
            tile,
            np,
            &mut Vec::new(),
        );
    });
    for (rows, tile) in bands.iter().zip(&tiles) {
        let np = rows.len() * ow;
        for co in 0..g.c_out {
            dst[co * p + rows.start * ow..][..np].copy_from_slice(&tile[co * np..][..np]);
        }
    }
}

/// Adds the bias to the first `n` values of each output plane of `out` (planes `stride` apart)
/// and applies the ReLU.
fn bias_relu(out: &mut [f32], bias: &[f32], n: usize, stride: usize, relu: bool) {
    for (co, b) in bias.iter().enumerate() {
        let plane = &mut out[co * stride..][..n];
        match relu {
            true => plane.iter_mut().for_each(|v| *v = (*v + b).max(0.0)),
            false => plane.iter_mut().for_each(|v| *v += b),
        }
    }
}

/// One image's input gradient over row bands: `dx` `(C, H, W)` from `dy` `(O, OH·OW)`.
fn input_grad_image_banded(g: &Geometry, dy: &[f32], w: &[f32], dx: &mut [f32]) {
    let kk = g.col_rows();
    sum_over_bands(g, dy, dx, |rows, dy_band, np, part| {
        let mut col = vec![0f32; kk * np];
        matmul(&mut col, w, true, dy_band, false, kk, g.c_out, np, false);
        col2im_rows(g, &col, part, rows.clone());
    });
}

/// One image's weight gradient over row bands, added into `dw` `(O, C·k·k)`.
fn weight_grad_image_banded(g: &Geometry, img: &[f32], dy: &[f32], dw: &mut [f32]) {
    let kk = g.col_rows();
    sum_over_bands(g, dy, dw, |rows, dy_band, np, part| {
        let mut col = vec![0f32; kk * np];
        im2col_rows(g, img, &mut col, rows.clone());
        matmul(part, dy_band, false, &col, true, g.c_out, np, kk, true);
    });
}

/// Adds into `dst` the sum over row bands of `f(rows, dy_band, band_pixels, part)`, each band
/// on its own thread adding into a zeroed part of `dst`'s size, a cache-sized band of rows
/// ([`rows_per_col_band`]) at a time; `dy_band` is the rows' columns of the output gradient
/// `dy` `(O, OH·OW)`, contiguous.
fn sum_over_bands(
    g: &Geometry,
    dy: &[f32],
    dst: &mut [f32],
    f: impl Fn(&Range<usize>, &[f32], usize, &mut Vec<f32>) + Sync,
) {
    let (p, ow) = (g.out_pixels(), g.out_w());
    let bands = row_bands(g.out_h());
    let mut parts: Vec<Vec<f32>> = bands.iter().map(|_| vec![0f32; dst.len()]).collect();
    let per = rows_per_col_band(g);
    for_bands(&bands, &mut parts, |rows, part| {
        // The thread's band in cache-sized bands, as the forward's.
        for start in rows.clone().step_by(per) {
            let band = start..(start + per).min(rows.end);
            let dy_band = gather_rows(dy, g.c_out, p, ow, &band);
            f(&band, &dy_band, band.len() * ow, part);
        }
    });
    sum_into(dst, &parts);
}

/// Runs `f(first_image, images_of_this_chunk, out_chunk)` over the batch split into contiguous
/// chunks, one thread each; `out` holds `per_image` values per image.
fn for_batch_chunks<F>(batch: usize, per_image: usize, out: &mut [f32], f: F)
where
    F: Fn(usize, usize, &mut [f32]) + Sync,
{
    let threads = workers(batch);
    let chunk = batch.div_ceil(threads);
    if threads <= 1 {
        f(0, batch, out);
        return;
    }
    rayon::scope(|s| {
        for (i, part) in out.chunks_mut(chunk * per_image).enumerate() {
            let f = &f;
            s.spawn(move |_| f(i * chunk, part.len() / per_image.max(1), part));
        }
    });
}

fn contiguous<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    crate::ops::contiguous_f32(s, l, "conv2d", what)
}

/// Forward: `relu?((B, C, H, W) ⋆ (O, C, k, k) + bias (O)) → (B, O, OH, OW)`, the bias and
/// the ReLU applied while the output tile is still in cache.
struct Conv2dOp {
    stride: usize,
    pad: usize,
    relu: bool,
}

impl CustomOp3 for Conv2dOp {
    fn name(&self) -> &'static str {
        "qpick-conv2d"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let g = Geometry::new(lx.dims(), lw.dims(), self.stride, self.pad)?;
        let (x, w) = (contiguous(sx, lx, "input")?, contiguous(sw, lw, "weight")?);
        let bias = contiguous(sb, lb, "bias")?;
        if bias.len() != g.c_out {
            candle_core::bail!(
                "conv2d: {} biases for {} output channels",
                bias.len(),
                g.c_out
            );
        }
        let (kk, p, img_len) = (g.col_rows(), g.out_pixels(), g.c_in * g.h * g.w);
        let mut out = vec![0f32; g.batch * g.c_out * p];
        if banded(&g) {
            for (n, dst) in out.chunks_mut(g.c_out * p).enumerate() {
                let img = &x[n * img_len..][..img_len];
                forward_image_banded(&g, img, w, bias, self.relu, dst);
            }
        } else {
            for_batch_chunks(g.batch, g.c_out * p, &mut out, |first, n, part| {
                // A 1×1 convolution's im2col is the image itself.
                let pointwise = g.k == 1 && g.stride == 1 && g.pad == 0;
                let mut col = Vec::new();
                for j in 0..n {
                    let img = &x[(first + j) * img_len..][..img_len];
                    let dst = &mut part[j * g.c_out * p..(j + 1) * g.c_out * p];
                    if pointwise {
                        matmul(dst, w, false, img, false, g.c_out, kk, p, false);
                        bias_relu(dst, bias, p, p, self.relu);
                    } else {
                        forward_rows(&g, img, w, bias, self.relu, 0..g.out_h(), dst, p, &mut col);
                    }
                }
            });
        }
        let shape = Shape::from((g.batch, g.c_out, g.out_h(), g.out_w()));
        Ok((CpuStorage::F32(out), shape))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _bias: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = crate::ops::through_relu(grad, res, self.relu)?;
        // No input gradient for an input nothing upstream learns from (the network's input):
        // it would be computed and thrown away.
        let dx = match x.track_op() {
            true => Some(grad.apply_op2_no_bwd(
                &w.contiguous()?,
                &InputGradOp {
                    stride: self.stride,
                    pad: self.pad,
                    h: x.dim(2)?,
                    w: x.dim(3)?,
                },
            )?),
            false => None,
        };
        let dw = x.contiguous()?.apply_op2_no_bwd(
            &grad,
            &WeightGradOp {
                stride: self.stride,
                pad: self.pad,
                k: w.dim(2)?,
            },
        )?;
        let db = grad.apply_op1_no_bwd(&BiasGradOp)?;
        Ok((dx, Some(dw), Some(db)))
    }
}

/// Bias gradient: `dY (B, O, OH, OW)` → `Σ dY (O)` over the batch and the pixels, one pass
/// over contiguous planes (candle's `sum((0, 2, 3))` walks it element by element with index
/// arithmetic: 17 % of a training step of the light network, by `perf`).
struct BiasGradOp;

impl candle_core::CustomOp1 for BiasGradOp {
    fn name(&self) -> &'static str {
        "qpick-conv2d-bias-grad"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let &[batch, c_out, oh, ow] = l.dims() else {
            candle_core::bail!("conv2d backward: bias gradient of {:?}", l.dims());
        };
        let dy = contiguous(s, l, "gradient")?;
        let p = oh * ow;
        let mut db = vec![0f64; c_out];
        for (i, plane) in dy.chunks(p.max(1)).take(batch * c_out).enumerate() {
            db[i % c_out] += plane.iter().map(|&v| v as f64).sum::<f64>();
        }
        let db: Vec<f32> = db.into_iter().map(|v| v as f32).collect();
        Ok((CpuStorage::F32(db), Shape::from(c_out)))
    }
}

/// Input gradient: `dY (B, O, OH, OW)` and `W` → `dX (B, C, H, W)`.
struct InputGradOp {
    stride: usize,
    pad: usize,
    h: usize,
    w: usize,
}

impl CustomOp2 for InputGradOp {
    fn name(&self) -> &'static str {
        "qpick-conv2d-input-grad"
    }

    fn cpu_fwd(
        &self,
        sg: &CpuStorage,
        lg: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (gd, wd) = (lg.dims(), lw.dims());
        let (&[batch, ..], &[_, c_in, ..]) = (gd, wd) else {
            candle_core::bail!("conv2d backward: bad shapes {gd:?}, {wd:?}");
        };
        let g = Geometry::new(&[batch, c_in, self.h, self.w], wd, self.stride, self.pad)?;
        if gd != [batch, g.c_out, g.out_h(), g.out_w()] {
            candle_core::bail!("conv2d backward: gradient {gd:?} does not match {g:?}");
        }
        let (dy, w) = (
            contiguous(sg, lg, "gradient")?,
            contiguous(sw, lw, "weight")?,
        );
        let (kk, p, img) = (g.col_rows(), g.out_pixels(), g.c_in * g.h * g.w);
        let mut dx = vec![0f32; batch * img];
        if banded(&g) {
            for (n, dxn) in dx.chunks_mut(img).enumerate() {
                input_grad_image_banded(&g, &dy[n * g.c_out * p..][..g.c_out * p], w, dxn);
            }
            return Ok((
                CpuStorage::F32(dx),
                Shape::from((batch, c_in, self.h, self.w)),
            ));
        }
        for_batch_chunks(batch, img, &mut dx, |first, n, part| {
            let mut col = vec![0f32; kk * p];
            for j in 0..n {
                let dyj = &dy[(first + j) * g.c_out * p..][..g.c_out * p];
                matmul(&mut col, w, true, dyj, false, kk, g.c_out, p, false);
                col2im(&g, &col, &mut part[j * img..(j + 1) * img]);
            }
        });
        Ok((
            CpuStorage::F32(dx),
            Shape::from((batch, c_in, self.h, self.w)),
        ))
    }
}

/// Weight gradient: `X (B, C, H, W)` and `dY (B, O, OH, OW)` → `dW (O, C, k, k)`.
struct WeightGradOp {
    stride: usize,
    pad: usize,
    k: usize,
}

impl CustomOp2 for WeightGradOp {
    fn name(&self) -> &'static str {
        "qpick-conv2d-weight-grad"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sg: &CpuStorage,
        lg: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (xd, gd) = (lx.dims(), lg.dims());
        let (&[_, c_in, ..], &[_, c_out, ..]) = (xd, gd) else {
            candle_core::bail!("conv2d backward: bad shapes {xd:?}, {gd:?}");
        };
        let g = Geometry::new(xd, &[c_out, c_in, self.k, self.k], self.stride, self.pad)?;
        if gd != [g.batch, c_out, g.out_h(), g.out_w()] {
            candle_core::bail!("conv2d backward: gradient {gd:?} does not match {g:?}");
        }
        let (x, dy) = (
            contiguous(sx, lx, "input")?,
            contiguous(sg, lg, "gradient")?,
        );
        let (kk, p) = (g.col_rows(), g.out_pixels());
        if banded(&g) {
            let img = g.c_in * g.h * g.w;
            let mut dw = vec![0f32; c_out * kk];
            for n in 0..g.batch {
                let dyn_ = &dy[n * c_out * p..][..c_out * p];
                weight_grad_image_banded(&g, &x[n * img..][..img], dyn_, &mut dw);
            }
            return Ok((
                CpuStorage::F32(dw),
                Shape::from((c_out, c_in, self.k, self.k)),
            ));
        }
        let threads = workers(g.batch);
        // One partial dW per thread, summed at the end.
        let mut partial = vec![0f32; threads * c_out * kk];
        let chunk = g.batch.div_ceil(threads);
        rayon::scope(|s| {
            for (t, dw) in partial.chunks_mut(c_out * kk).enumerate() {
                s.spawn(move |_| {
                    let mut col = vec![0f32; kk * p];
                    let end = ((t + 1) * chunk).min(g.batch);
                    for n in t * chunk..end {
                        im2col(
                            &g,
                            &x[n * g.c_in * g.h * g.w..][..g.c_in * g.h * g.w],
                            &mut col,
                        );
                        let dyn_ = &dy[n * c_out * p..][..c_out * p];
                        matmul(dw, dyn_, false, &col, true, c_out, p, kk, true);
                    }
                });
            }
        });
        let mut dw = partial[..c_out * kk].to_vec();
        for part in partial.chunks(c_out * kk).skip(1) {
            for (a, b) in dw.iter_mut().zip(part) {
                *a += b;
            }
        }
        Ok((
            CpuStorage::F32(dw),
            Shape::from((c_out, c_in, self.k, self.k)),
        ))
    }
}

/// `conv.forward(x)` through the op above: the same values and gradients as candle's
/// `conv2d` (tested against it and against the definition), for square kernels, equal strides
/// and paddings, no dilation or groups (everything the light and unet networks use). Other
/// configurations fall back to candle.
pub fn conv2d(x: &Tensor, conv: &Conv2d) -> Result<Tensor> {
    fused(x, conv, None, false)
}

/// The convolution and bias of `bn(conv(·))` with an inference-mode batch norm folded in.
fn fold_batch_norm(conv: &Conv2d, bn: &BatchNorm) -> Result<Conv2d> {
    let w = conv.weight();
    let c_out = w.dim(0)?;
    let bias = match conv.bias() {
        Some(b) => b.clone(),
        None => Tensor::zeros(c_out, w.dtype(), w.device())?,
    };
    let inv_std = (bn.running_var() + bn.eps())?.sqrt()?.recip()?;
    let (gamma, beta) = match bn.weight_and_bias() {
        Some((g, b)) => (g.clone(), b.clone()),
        None => (
            Tensor::ones(c_out, w.dtype(), w.device())?,
            Tensor::zeros(c_out, w.dtype(), w.device())?,
        ),
    };
    let scale = (gamma * inv_std)?;
    let w = w.broadcast_mul(&scale.reshape((c_out, 1, 1, 1))?)?;
    let bias = ((bias - bn.running_mean())? * &scale)?.add(&beta)?;
    Ok(Conv2d::new(w, Some(bias), *conv.config()))
}

/// `relu(bn(conv(x)))` with the batch norm in inference mode folded into the convolution
/// (`w·γ/σ`, `(b − μ)·γ/σ + β`, σ = √(var + ε)): one pass over the output instead of five.
/// The folding is written in candle ops, so gradients still reach `w`, `b`, `γ` and `β`.
pub fn conv_bn_relu_inference(
    x: &Tensor,
    conv: &Conv2d,
    bn: &BatchNorm,
    relu: bool,
) -> Result<Tensor> {
    fused(x, conv, Some(bn), relu)
}

thread_local! {
    static CANDLE_REFERENCE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with every convolution of this thread computed by candle's own ops (conv2d, then
/// batch norm, then ReLU), and every batch norm of `batch_norm::batch_norm_relu` by candle-nn:
/// the reference the fast path is checked against.
pub fn with_candle_reference<T>(f: impl FnOnce() -> T) -> T {
    let before = CANDLE_REFERENCE.with(|c| c.replace(true));
    let out = f();
    CANDLE_REFERENCE.with(|c| c.set(before));
    out
}

/// Whether [`with_candle_reference`] is in force on this thread.
pub(crate) fn is_candle_reference() -> bool {
    CANDLE_REFERENCE.with(|c| c.get())
}

fn fused(x: &Tensor, conv: &Conv2d, bn: Option<&BatchNorm>, relu: bool) -> Result<Tensor> {
    let cfg = conv.config();
    let w = conv.weight();
    let c_out = w.dim(0)?;
    let square = w.dim(2)? == w.dim(3)?;
    if is_candle_reference()
        || cfg.dilation != 1
        || cfg.groups != 1
        || !square
        || x.dtype() != DType::F32
    {
        let mut y = candle_core::Module::forward(conv, x)?;
        if let Some(bn) = bn {
            y = candle_core::ModuleT::forward_t(bn, &y, false)?;
        }
        return if relu { y.relu() } else { Ok(y) };
    }
    let folded;
    let conv = match bn {
        None => conv,
        Some(bn) => {
            folded = fold_batch_norm(conv, bn)?;
            &folded
        }
    };
    let bias = match conv.bias() {
        Some(b) => b.clone(),
        None => Tensor::zeros(c_out, DType::F32, x.device())?,
    };
    let w = conv.weight();
    x.contiguous()?.apply_op3(
        &w.contiguous()?,
        &bias.contiguous()?,
        Conv2dOp {
            stride: cfg.stride,
            pad: cfg.padding,
            relu,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};
    use candle_nn::Conv2dConfig;

    fn max_rel_err(a: &Tensor, b: &Tensor) -> f32 {
        let scale = b.abs().unwrap().max_all().unwrap();
        let scale = scale.to_scalar::<f32>().unwrap().max(1e-6);
        let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
        d.to_scalar::<f32>().unwrap() / scale
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    /// The convolution by its definition: the output, and the input and weight gradients of
    /// `Σ probe·output`, each as a plain loop over every tap.
    fn naive(
        x: &Tensor,
        w: &Tensor,
        probe: &Tensor,
        stride: usize,
        pad: usize,
    ) -> (Tensor, Tensor, Tensor) {
        let (b, c, h, wd) = x.dims4().unwrap();
        let (o, _, k, _) = w.dims4().unwrap();
        let (oh, ow) = (
            (h + 2 * pad - k) / stride + 1,
            (wd + 2 * pad - k) / stride + 1,
        );
        let (xv, wv, pv) = (values(x), values(w), values(probe));
        let mut out = vec![0f32; b * o * oh * ow];
        let mut dx = vec![0f32; xv.len()];
        let mut dw = vec![0f32; wv.len()];
        for n in 0..b {
            for oc in 0..o {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let oi = ((n * o + oc) * oh + oy) * ow + ox;
                        for ic in 0..c {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let iy = (oy * stride + ky) as isize - pad as isize;
                                    let ix = (ox * stride + kx) as isize - pad as isize;
                                    if iy < 0 || ix < 0 || iy as usize >= h || ix as usize >= wd {
                                        continue;
                                    }
                                    let xi = ((n * c + ic) * h + iy as usize) * wd + ix as usize;
                                    let wi = ((oc * c + ic) * k + ky) * k + kx;
                                    out[oi] += xv[xi] * wv[wi];
                                    dx[xi] += pv[oi] * wv[wi];
                                    dw[wi] += pv[oi] * xv[xi];
                                }
                            }
                        }
                    }
                }
            }
        }
        let t = |v: Vec<f32>, d: &[usize]| Tensor::from_vec(v, d, &Device::Cpu).unwrap();
        (t(out, &[b, o, oh, ow]), t(dx, x.dims()), t(dw, w.dims()))
    }

    proptest::proptest! {
        // A fixed seed: the same 64 shapes on every run, so CI cannot meet a new case of
        // candle's own backward failing (the reference here is the definition, not candle).
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20261215),
            ..proptest::prelude::ProptestConfig::default()
        })]
        #[test]
        fn values_and_gradients_match_the_definition_and_candle(
            k in 1usize..6, stride in 1usize..4, pad_raw in 0usize..3,
            b in 1usize..4, c in 1usize..6, o in 1usize..7, dh in 0usize..9, dw in 0usize..11,
        ) {
            let dev = Device::Cpu;
            let pad = pad_raw.min(k);
            let (h, w) = (k + dh, k + dw);
            let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (b, c, h, w), &dev).unwrap()).unwrap();
            let wt = Var::from_tensor(&Tensor::randn(0f32, 1.0, (o, c, k, k), &dev).unwrap()).unwrap();
            let bias = Tensor::randn(0f32, 1.0, o, &dev).unwrap();
            let cfg = Conv2dConfig { padding: pad, stride, ..Default::default() };
            let layer = Conv2d::new(wt.as_tensor().clone(), Some(bias.clone()), cfg);
            let ours = conv2d(x.as_tensor(), &layer).unwrap();
            let candle = candle_core::Module::forward(&layer, x.as_tensor()).unwrap();
            let probe = Tensor::randn(0f32, 1.0, ours.dims(), &dev).unwrap();
            let (reference, dx, dw) = naive(x.as_tensor(), wt.as_tensor(), &probe, stride, pad);
            let reference = reference.broadcast_add(&bias.reshape((1, o, 1, 1)).unwrap()).unwrap();
            proptest::prop_assert_eq!(ours.dims(), reference.dims());
            proptest::prop_assert!(max_rel_err(&ours, &reference) <= 1e-4);
            proptest::prop_assert!(max_rel_err(&ours, &candle) <= 1e-4);
            let grads = (&ours * &probe).unwrap().sum_all().unwrap().backward().unwrap();
            let gx = grads.get(x.as_tensor()).unwrap();
            let gw = grads.get(wt.as_tensor()).unwrap();
            proptest::prop_assert!(max_rel_err(gx, &dx) <= 1e-4, "input gradient");
            proptest::prop_assert!(max_rel_err(gw, &dw) <= 1e-4, "weight gradient");
            // candle's own backward where it works: for some strided shapes (k = 1, stride 2,
            // an odd width) its transposed convolution comes out a column short and the
            // backward pass fails with a shape mismatch; with padding ≥ the kernel (k = 1,
            // stride 3, padding 1) it panics with a capacity overflow, so it is not asked.
            let candle_backward = match pad < k {
                true => (&candle * &probe).unwrap().sum_all().unwrap().backward().ok(),
                false => None,
            };
            if let Some(theirs) = candle_backward {
                let tx = theirs.get(x.as_tensor()).unwrap();
                if tx.dims() == gx.dims() {
                    proptest::prop_assert!(max_rel_err(gx, tx) <= 1e-4);
                }
                let tw = theirs.get(wt.as_tensor()).unwrap();
                proptest::prop_assert!(max_rel_err(gw, tw) <= 1e-4);
            }
        }
    }

    #[test]
    fn a_single_image_split_by_output_rows_over_the_cores_matches_the_definition() {
        let dev = Device::Cpu;
        // The light network's stem, its strided convolution and a 3×3 block, one image each
        // (a training step), and an odd-sized strided one.
        for (c, o, h, w, k, stride, pad) in [
            (4, 16, 224, 224, 4, 4, 0),
            (16, 32, 56, 56, 3, 2, 1),
            (32, 32, 28, 28, 3, 1, 1),
            (16, 40, 57, 45, 3, 2, 1),
        ] {
            let g = Geometry::new(&[1, c, h, w], &[o, c, k, k], stride, pad).unwrap();
            assert_eq!(banded(&g), cores() > 1, "{g:?}");
            let x =
                Var::from_tensor(&Tensor::randn(0f32, 1.0, (1, c, h, w), &dev).unwrap()).unwrap();
            let wt =
                Var::from_tensor(&Tensor::randn(0f32, 1.0, (o, c, k, k), &dev).unwrap()).unwrap();
            let cfg = Conv2dConfig {
                padding: pad,
                stride,
                ..Default::default()
            };
            let layer = Conv2d::new(wt.as_tensor().clone(), None, cfg);
            let ours = conv2d(x.as_tensor(), &layer).unwrap();
            let probe = Tensor::randn(0f32, 1.0, ours.dims(), &dev).unwrap();
            let (reference, dx, dw) = naive(x.as_tensor(), wt.as_tensor(), &probe, stride, pad);
            assert!(max_rel_err(&ours, &reference) <= 1e-4);
            let grads = (&ours * &probe)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            assert!(
                max_rel_err(grads.get(x.as_tensor()).unwrap(), &dx) <= 1e-4,
                "input gradient"
            );
            assert!(
                max_rel_err(grads.get(wt.as_tensor()).unwrap(), &dw) <= 1e-4,
                "weight gradient"
            );
        }
    }

    #[test]
    fn a_batch_in_several_cache_bands_of_output_rows_matches_the_definition() {
        let dev = Device::Cpu;
        // Wide inputs with many channels: one output row per band, and four per band with
        // the last of 13 rows alone; two images (the batch path).
        for (c, o, h, w, k, stride, pad, per) in
            [(64, 8, 19, 70, 3, 1, 1, 1), (40, 5, 25, 90, 3, 2, 1, 4)]
        {
            let g = Geometry::new(&[2, c, h, w], &[o, c, k, k], stride, pad).unwrap();
            assert_eq!(rows_per_col_band(&g), per, "{g:?}");
            let x = Tensor::randn(0f32, 1.0, (2, c, h, w), &dev).unwrap();
            let wt = Tensor::randn(0f32, 1.0, (o, c, k, k), &dev).unwrap();
            let bias = Tensor::randn(0f32, 1.0, o, &dev).unwrap();
            let cfg = Conv2dConfig {
                padding: pad,
                stride,
                ..Default::default()
            };
            let layer = Conv2d::new(wt.clone(), Some(bias.clone()), cfg);
            let ours = conv2d(&x, &layer).unwrap();
            let probe = Tensor::zeros(ours.dims(), DType::F32, &dev).unwrap();
            let (reference, _, _) = naive(&x, &wt, &probe, stride, pad);
            let reference = reference
                .broadcast_add(&bias.reshape((1, o, 1, 1)).unwrap())
                .unwrap();
            assert!(max_rel_err(&ours, &reference) <= 1e-4, "{g:?}");
        }
    }

    #[test]
    fn row_bands_cover_every_output_row_once() {
        for oh in [1, 2, 3, 7, 28, 56] {
            let bands = row_bands(oh);
            assert_eq!(bands.first().map(|r| r.start), Some(0));
            assert_eq!(bands.last().map(|r| r.end), Some(oh));
            assert!(bands
                .windows(2)
                .all(|p| p[0].end == p[1].start && !p[0].is_empty()));
            assert!(bands.len() <= cores());
        }
    }

    #[test]
    fn folded_batch_norm_equals_convolution_then_batch_norm_then_relu() {
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (2, 3, 9, 8), &dev).unwrap()).unwrap();
        let w = Var::from_tensor(&Tensor::randn(0f32, 1.0, (5, 3, 3, 3), &dev).unwrap()).unwrap();
        let cb = Tensor::randn(0f32, 1.0, 5, &dev).unwrap();
        let (bn, gamma, beta) = crate::ops::random_batch_norm(5, &dev);
        let cfg = Conv2dConfig {
            padding: 1,
            stride: 1,
            ..Default::default()
        };
        let conv = Conv2d::new(w.as_tensor().clone(), Some(cb), cfg);
        let ours = conv_bn_relu_inference(x.as_tensor(), &conv, &bn, true).unwrap();
        let y = candle_core::Module::forward(&conv, x.as_tensor()).unwrap();
        let theirs = candle_core::ModuleT::forward_t(&bn, &y, false)
            .unwrap()
            .relu()
            .unwrap();
        assert!(max_rel_err(&ours, &theirs) <= 1e-4);
        let probe = Tensor::randn(0f32, 1.0, ours.dims(), &dev).unwrap();
        let ga = (&ours * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gb = (&theirs * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for v in [&x, &w, &gamma, &beta] {
            let (a, b) = (
                ga.get(v.as_tensor()).unwrap(),
                gb.get(v.as_tensor()).unwrap(),
            );
            assert!(max_rel_err(a, b) <= 1e-4, "{:?}", v.dims());
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let dev = Device::Cpu;
        let x0 = Tensor::randn(0f32, 1.0, (2, 3, 7, 6), &dev).unwrap();
        let w0 = Tensor::randn(0f32, 1.0, (4, 3, 3, 3), &dev).unwrap();
        let probe = Tensor::randn(0f32, 1.0, (2, 4, 4, 3), &dev).unwrap();
        let cfg = Conv2dConfig {
            padding: 1,
            stride: 2,
            ..Default::default()
        };
        let loss = |x: &Tensor, w: &Tensor| -> f64 {
            let y = conv2d(x, &Conv2d::new(w.clone(), None, cfg)).unwrap();
            let y = y.to_dtype(DType::F64).unwrap();
            let p = probe.to_dtype(DType::F64).unwrap();
            (y * p)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f64>()
                .unwrap()
        };
        let (x, w) = (
            Var::from_tensor(&x0).unwrap(),
            Var::from_tensor(&w0).unwrap(),
        );
        let y = conv2d(
            x.as_tensor(),
            &Conv2d::new(w.as_tensor().clone(), None, cfg),
        )
        .unwrap();
        let grads = (y * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        let eps = 1e-2f32;
        for (v, is_x) in [(&x, true), (&w, false)] {
            let base = values(v.as_tensor());
            let g = values(grads.get(v.as_tensor()).unwrap());
            for i in (0..base.len()).step_by(7) {
                let bump = |d: f32| {
                    let mut b = base.clone();
                    b[i] += d;
                    let t = Tensor::from_vec(b, v.as_tensor().dims(), &dev).unwrap();
                    if is_x {
                        loss(&t, &w0)
                    } else {
                        loss(&x0, &t)
                    }
                };
                let numeric = (bump(eps) - bump(-eps)) / (2.0 * eps as f64);
                let analytic = g[i] as f64;
                assert!(
                    (numeric - analytic).abs() <= 1e-2 * (1.0 + analytic.abs()),
                    "{} [{i}]: numeric {numeric} vs analytic {analytic}",
                    if is_x { "dx" } else { "dw" }
                );
            }
        }
    }
}
