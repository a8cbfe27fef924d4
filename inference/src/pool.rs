//! Pooling and padding ops candle 0.11 lacks or has only in part, differentiable.
//!
//! * [`max_pool2d`]: k×k, stride s, padding p max-pool (DenseNet's stem 3×3/2/1). On f32 maps it
//!   is one custom op, one pass forward and one backward; candle's own backward only supports
//!   k = s.
//! * [`avg_pool2x2`]: candle's 2×2/2 average pool, refusing odd sizes (its gradient is wrong
//!   there).
//! * [`pad_with_value`]: constant padding along one axis.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};

/// Differentiable 2-D max-pool of `(B, C, H, W)`: square window `kernel`, `stride`, zero-cost
/// `padding` (padded cells are −∞, as PyTorch's `MaxPool2d(kernel, stride, padding)`), floor
/// mode. The gradient goes to each window's maximum, the first in row-major order where cells
/// tie (as PyTorch's).
pub fn max_pool2d(x: &Tensor, kernel: usize, stride: usize, padding: usize) -> Result<Tensor> {
    if x.dtype() != DType::F32 {
        return max_pool2d_by_slices(x, kernel, stride, padding);
    }
    let (_b, _c, h, w) = x.dims4()?;
    let window = Window::new(kernel, stride, padding, h, w)?;
    x.contiguous()?.apply_op1(MaxPoolOp(window))
}

/// A pooling window over an `h × w` plane and the `oh × ow` outputs it gives.
#[derive(Debug, Clone, Copy)]
struct Window {
    kernel: usize,
    stride: usize,
    padding: usize,
    h: usize,
    w: usize,
    oh: usize,
    ow: usize,
}

impl Window {
    fn new(kernel: usize, stride: usize, padding: usize, h: usize, w: usize) -> Result<Self> {
        if padding * 2 > kernel {
            candle_core::bail!(
                "max_pool2d: padding {padding} must be at most half of kernel {kernel}"
            );
        }
        let oh = pool_out_len(h, kernel, stride, padding)?;
        let ow = pool_out_len(w, kernel, stride, padding)?;
        Ok(Self {
            kernel,
            stride,
            padding,
            h,
            w,
            oh,
            ow,
        })
    }

    /// The input rows (or columns) that output `o` of a side of `len` cells reads.
    fn span(&self, o: usize, len: usize) -> std::ops::Range<usize> {
        let first = (o * self.stride) as isize - self.padding as isize;
        let last = (first + self.kernel as isize).min(len as isize);
        first.max(0) as usize..last.max(0) as usize
    }

    /// The flat index in its plane of the first maximum of output `(oy, ox)`'s window, and it.
    fn argmax(&self, plane: &[f32], oy: usize, ox: usize) -> (usize, f32) {
        let (mut at, mut best) = (usize::MAX, f32::NEG_INFINITY);
        for iy in self.span(oy, self.h) {
            let row = &plane[iy * self.w..][..self.w];
            for ix in self.span(ox, self.w) {
                // `>` keeps the first of equal values; a NaN is taken so that it propagates.
                if at == usize::MAX || row[ix] > best || row[ix].is_nan() {
                    (at, best) = (iy * self.w + ix, row[ix]);
                }
            }
        }
        (at, best)
    }

    /// The `(B, C)` of a map this window fits, or an error naming both.
    fn check(&self, dims: &[usize]) -> Result<(usize, usize)> {
        match dims {
            &[b, c, h, w] if h == self.h && w == self.w => Ok((b, c)),
            _ => candle_core::bail!(
                "max_pool2d: map {dims:?} for a window over {}×{}",
                self.h,
                self.w
            ),
        }
    }
}

/// Forward: the window maxima, one plane per task over the machine's cores.
struct MaxPoolOp(Window);

impl CustomOp1 for MaxPoolOp {
    fn name(&self) -> &'static str {
        "qpick-max-pool2d"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        use rayon::prelude::*;
        let win = self.0;
        let (b, c) = win.check(l.dims())?;
        let x = crate::ops::contiguous_f32(s, l, "max_pool2d", "input")?;
        let (hw, out_hw) = (win.h * win.w, win.oh * win.ow);
        let mut y = vec![0f32; b * c * out_hw];
        y.par_chunks_mut(out_hw.max(1))
            .zip(x.par_chunks(hw.max(1)))
            .for_each(|(dst, plane)| {
                for oy in 0..win.oh {
                    for ox in 0..win.ow {
                        dst[oy * win.ow + ox] = win.argmax(plane, oy, ox).1;
                    }
                }
            });
        Ok((CpuStorage::F32(y), Shape::from((b, c, win.oh, win.ow))))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let dx = x.apply_op2_no_bwd(&grad.contiguous()?, &MaxPoolGradOp(self.0))?;
        Ok(Some(dx))
    }
}

/// Backward: each output's gradient added at its window's first maximum.
struct MaxPoolGradOp(Window);

impl CustomOp2 for MaxPoolGradOp {
    fn name(&self) -> &'static str {
        "qpick-max-pool2d-grad"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sg: &CpuStorage,
        lg: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        use rayon::prelude::*;
        let win = self.0;
        let (b, c) = win.check(lx.dims())?;
        if lg.dims() != [b, c, win.oh, win.ow] {
            candle_core::bail!(
                "max_pool2d backward: gradient {:?} for input {:?}",
                lg.dims(),
                lx.dims()
            );
        }
        let x = crate::ops::contiguous_f32(sx, lx, "max_pool2d", "input")?;
        let g = crate::ops::contiguous_f32(sg, lg, "max_pool2d", "gradient")?;
        let (hw, out_hw) = (win.h * win.w, win.oh * win.ow);
        let mut dx = vec![0f32; b * c * hw];
        dx.par_chunks_mut(hw.max(1))
            .zip(x.par_chunks(hw.max(1)).zip(g.par_chunks(out_hw.max(1))))
            .for_each(|(dst, (plane, grad))| {
                for oy in 0..win.oh {
                    for ox in 0..win.ow {
                        let (at, _) = win.argmax(plane, oy, ox);
                        if at != usize::MAX {
                            dst[at] += grad[oy * win.ow + ox];
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(dx), lx.shape().clone()))
    }
}

/// Pads `x` along `dim` with `left`/`right` entries of a constant `value` (differentiable).
pub fn pad_with_value(
    x: &Tensor,
    dim: usize,
    left: usize,
    right: usize,
    value: f64,
) -> Result<Tensor> {
    if left == 0 && right == 0 {
        return Ok(x.clone());
    }
    let mut parts = Vec::with_capacity(3);
    let mut dims = x.dims().to_vec();
    if left > 0 {
        dims[dim] = left;
        parts.push(Tensor::full(value, dims.as_slice(), x.device())?.to_dtype(x.dtype())?);
    }
    parts.push(x.clone());
    if right > 0 {
        dims[dim] = right;
        parts.push(Tensor::full(value, dims.as_slice(), x.device())?.to_dtype(x.dtype())?);
    }
    Tensor::cat(&parts, dim)
}

/// `x[.., start + i*stride, ..]` for `i in 0..count` along `dim` (differentiable).
/// Requires `start + count * stride <= x.dim(dim)`.
fn strided_slice(
    x: &Tensor,
    dim: usize,
    start: usize,
    count: usize,
    stride: usize,
) -> Result<Tensor> {
    let x = x.narrow(dim, start, count * stride)?;
    if stride == 1 {
        return Ok(x);
    }
    let mut split = x.dims().to_vec();
    split[dim] = count;
    split.insert(dim + 1, stride);
    x.reshape(split.as_slice())?
        .narrow(dim + 1, 0, 1)?
        .squeeze(dim + 1)
}

/// Output length of a pooling window over `len` (floor mode, as PyTorch).
fn pool_out_len(len: usize, kernel: usize, stride: usize, padding: usize) -> Result<usize> {
    if kernel == 0 || stride == 0 || len + 2 * padding < kernel {
        candle_core::bail!(
            "max_pool2d: window {kernel} (stride {stride}, padding {padding}) does not fit a size of {len}"
        );
    }
    Ok((len + 2 * padding - kernel) / stride + 1)
}

/// Max over `kernel` strided slices along `dim` of an already padded tensor.
fn max_pool_1d(
    xp: &Tensor,
    dim: usize,
    kernel: usize,
    stride: usize,
    out: usize,
) -> Result<Tensor> {
    let mut acc = strided_slice(xp, dim, 0, out, stride)?;
    for k in 1..kernel {
        acc = acc.maximum(&strided_slice(xp, dim, k, out, stride)?)?;
    }
    Ok(acc)
}

/// [`max_pool2d`] as a separable max over strided slices of candle ops, so candle's autograd
/// differentiates it for any kernel/stride (its own `max_pool2d` backward requires kernel =
/// stride): a dozen passes over the map. The path of maps that are not f32, and the reference
/// the one-pass op is tested against. The gradient goes to the window's maximum.
fn max_pool2d_by_slices(
    x: &Tensor,
    kernel: usize,
    stride: usize,
    padding: usize,
) -> Result<Tensor> {
    let (_b, _c, h, w) = x.dims4()?;
    if padding * 2 > kernel {
        candle_core::bail!("max_pool2d: padding {padding} must be at most half of kernel {kernel}");
    }
    let ho = pool_out_len(h, kernel, stride, padding)?;
    let wo = pool_out_len(w, kernel, stride, padding)?;
    // Right/bottom padding so that every strided slice fits (the extra cells are never selected).
    let need = |len: usize, out: usize| (kernel - 1 + out * stride).saturating_sub(len + padding);
    let xp = pad_with_value(x, 3, padding, need(w, wo), f64::NEG_INFINITY)?;
    let xp = max_pool_1d(&xp, 3, kernel, stride, wo)?;
    let xp = pad_with_value(&xp, 2, padding, need(h, ho), f64::NEG_INFINITY)?;
    max_pool_1d(&xp, 2, kernel, stride, ho)
}

/// 2×2 average pool, stride 2 (DenseNet's transitions), refusing odd sizes: candle's avg-pool
/// gradient is only right when the size is divisible by the kernel.
pub fn avg_pool2x2(x: &Tensor) -> Result<Tensor> {
    let (_b, _c, h, w) = x.dims4()?;
    if h % 2 != 0 || w % 2 != 0 {
        candle_core::bail!(
            "avg_pool2x2 needs even sizes, got {h}×{w} (pad the input to a multiple of 32)"
        );
    }
    x.avg_pool2d(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    #[test]
    fn the_one_pass_op_gives_the_slices_values_and_gradients() {
        let dev = Device::Cpu;
        // The stem's window on an odd and an even map, and others.
        for (shape, k, s, p) in [
            ((2, 3, 17, 12), 3, 2, 1),
            ((1, 2, 16, 16), 3, 2, 1),
            ((1, 1, 9, 8), 2, 2, 0),
            ((2, 2, 7, 5), 3, 1, 1),
        ] {
            let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, shape, &dev).unwrap()).unwrap();
            let ours = max_pool2d(x.as_tensor(), k, s, p).unwrap();
            let theirs = max_pool2d_by_slices(x.as_tensor(), k, s, p).unwrap();
            assert_eq!(ours.dims(), theirs.dims());
            assert_eq!(values(&ours), values(&theirs), "{shape:?} k{k} s{s} p{p}");
            let probe = Tensor::randn(0f32, 1.0, ours.dims(), &dev).unwrap();
            let grad = |y: &Tensor| {
                let g = (y * &probe).unwrap().sum_all().unwrap().backward().unwrap();
                values(g.get(x.as_tensor()).unwrap())
            };
            let (a, b) = (grad(&ours), grad(&theirs));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0f32, |m, (u, v)| m.max((u - v).abs()));
            assert!(worst <= 1e-5, "{shape:?}: gradients differ by {worst}");
        }
    }

    #[test]
    fn a_tie_sends_the_gradient_to_the_first_maximum_once() {
        let dev = Device::Cpu;
        // A ReLU'd map is mostly ties at zero.
        let x = Var::from_tensor(&Tensor::zeros((1, 1, 4, 4), DType::F32, &dev).unwrap()).unwrap();
        let y = max_pool2d(x.as_tensor(), 2, 2, 0).unwrap();
        let g = y.sum_all().unwrap().backward().unwrap();
        let dx = values(g.get(x.as_tensor()).unwrap());
        let mut expected = vec![0f32; 16];
        for at in [0, 2, 8, 10] {
            expected[at] = 1.0;
        }
        assert_eq!(dx, expected);
    }

    #[test]
    fn a_window_wider_than_its_padding_allows_is_an_error() {
        let x = Tensor::zeros((1, 1, 4, 4), DType::F32, &Device::Cpu).unwrap();
        let err = max_pool2d(&x, 2, 1, 2).unwrap_err().to_string();
        assert!(
            err.contains("padding 2 must be at most half of kernel 2"),
            "{err}"
        );
    }
}
