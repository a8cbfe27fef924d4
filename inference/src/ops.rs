//! Differentiable operations candle lacks on the CPU, built from ops that have a backward:
//! bilinear upsampling as two matmuls with interpolation matrices, and bilinear sampling of a
//! map at one (fractional) point as a weighted 4-neighbour `index_select`.

use candle_core::{DType, Device, Result, Tensor};

/// Row-stochastic `(n_out, n_in)` matrix of 1-D linear interpolation with PyTorch's
/// `align_corners = False` convention (`src = (dst + ½)·n_in/n_out − ½`, clamped at the edges).
pub fn interpolation_matrix(n_in: usize, n_out: usize) -> Vec<f32> {
    let mut m = vec![0f32; n_out * n_in];
    let scale = n_in as f64 / n_out as f64;
    for o in 0..n_out {
        let src = ((o as f64 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(n_in - 1);
        let i1 = (i0 + 1).min(n_in - 1);
        let l = (src - i0 as f64) as f32;
        m[o * n_in + i0] += 1.0 - l;
        m[o * n_in + i1] += l;
    }
    m
}

/// Bilinear resize of `(B, C, h, w)` to `(B, C, out_h, out_w)` as `A_h · X · A_wᵀ`; the
/// gradient flows through both matmuls (candle's `upsample_bilinear2d` has no backward).
pub fn upsample_bilinear(x: &Tensor, out_h: usize, out_w: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let dev = x.device();
    let dt = x.dtype();
    let a_w = Tensor::from_vec(interpolation_matrix(w, out_w), (out_w, w), dev)?.to_dtype(dt)?;
    let a_h = Tensor::from_vec(interpolation_matrix(h, out_h), (out_h, h), dev)?.to_dtype(dt)?;
    // Along width: (B·C·h, w) · (w, out_w).
    let xw = x.reshape((b * c * h, w))?.matmul(&a_w.t()?)?;
    // Along height: (out_h, h) · (h, out_w) for each of B·C maps.
    let xw = xw.reshape((b * c, h, out_w))?;
    let a_h = a_h.unsqueeze(0)?.broadcast_as((b * c, out_h, h))?;
    a_h.contiguous()?.matmul(&xw)?.reshape((b, c, out_h, out_w))
}

/// A custom op's f32 operand as one contiguous slice, or an error naming the op (`op`) and the
/// operand (`what`).
pub(crate) fn contiguous_f32<'a>(
    s: &'a candle_core::CpuStorage,
    l: &candle_core::Layout,
    op: &str,
    what: &str,
) -> Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(data) = s else {
        candle_core::bail!("{op}: {what} must be f32");
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&data[a..b]),
        None => candle_core::bail!("{op}: {what} must be contiguous"),
    }
}

/// An op's output gradient taken back through the ReLU it ended with (when `relu`): kept only
/// where the output `res` is positive. Contiguous.
pub(crate) fn through_relu(grad: &Tensor, res: &Tensor, relu: bool) -> Result<Tensor> {
    match relu {
        true => (grad * res.gt(0f32)?.to_dtype(grad.dtype())?)?,
        false => grad.clone(),
    }
    .contiguous()
}

/// `f(a[i], b[i])` for every i of two equal-length slices, in chunks over the machine's cores.
fn zip_map(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 15;
    let mut out = vec![0f32; a.len()];
    out.par_chunks_mut(CHUNK)
        .zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK)))
        .for_each(|(o, (a, b))| {
            for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
                *o = f(a, b);
            }
        });
    out
}

/// `relu(a + b)` of two tensors of one shape in one pass (a residual block's join), and its
/// backward: the gradient, where the output is positive, to both. candle's add then ReLU is
/// two passes and two buffers, each op through candle's own thread pool.
pub(crate) fn add_relu(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    if a.dtype() != DType::F32 || a.dims() != b.dims() {
        return (a + b)?.relu();
    }
    a.contiguous()?.apply_op2(&b.contiguous()?, AddReluOp)
}

struct AddReluOp;

impl candle_core::CustomOp2 for AddReluOp {
    fn name(&self) -> &'static str {
        "qpick-add-relu"
    }

    fn cpu_fwd(
        &self,
        s_a: &candle_core::CpuStorage,
        l_a: &candle_core::Layout,
        s_b: &candle_core::CpuStorage,
        l_b: &candle_core::Layout,
    ) -> Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let a = contiguous_f32(s_a, l_a, "add_relu", "left operand")?;
        let b = contiguous_f32(s_b, l_b, "add_relu", "right operand")?;
        if a.len() != b.len() {
            candle_core::bail!("add_relu: {:?} and {:?}", l_a.dims(), l_b.dims());
        }
        let out = zip_map(a, b, |a, b| (a + b).max(0.0));
        Ok((candle_core::CpuStorage::F32(out), l_a.shape().clone()))
    }

    fn bwd(
        &self,
        _a: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let g = through_relu(grad, res, true)?;
        Ok((Some(g.clone()), Some(g)))
    }
}

/// `q + bound·tanh(raw)` of two tensors of one shape in one pass, split over the cores (the
/// `refine-bounded` backbone's join of its light map and its correction); its backward: the
/// gradient to `q`, and `g·bound·(1 − tanh²(raw))` to `raw`. candle's tanh, scale and add are
/// three single-threaded passes over the 16 full-resolution maps. Under
/// [`crate::conv::with_candle_reference`] it is those candle ops.
pub(crate) fn add_bounded(q: &Tensor, raw: &Tensor, bound: f64) -> Result<Tensor> {
    if q.dtype() != DType::F32 || q.dims() != raw.dims() || crate::conv::is_candle_reference() {
        return q + (raw.tanh()? * bound)?;
    }
    q.contiguous()?
        .apply_op2(&raw.contiguous()?, AddBoundedOp { bound })
}

struct AddBoundedOp {
    bound: f64,
}

impl candle_core::CustomOp2 for AddBoundedOp {
    fn name(&self) -> &'static str {
        "qpick-add-bounded"
    }

    fn cpu_fwd(
        &self,
        s_q: &candle_core::CpuStorage,
        l_q: &candle_core::Layout,
        s_raw: &candle_core::CpuStorage,
        l_raw: &candle_core::Layout,
    ) -> Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let q = contiguous_f32(s_q, l_q, "add_bounded", "map")?;
        let raw = contiguous_f32(s_raw, l_raw, "add_bounded", "correction")?;
        if q.len() != raw.len() {
            candle_core::bail!("add_bounded: {:?} and {:?}", l_q.dims(), l_raw.dims());
        }
        let bound = self.bound as f32;
        let out = zip_map(q, raw, |q, r| q + r.tanh() * bound);
        Ok((candle_core::CpuStorage::F32(out), l_q.shape().clone()))
    }

    fn bwd(
        &self,
        _q: &Tensor,
        raw: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let slope = ((1.0 - raw.tanh()?.sqr()?)? * self.bound)?;
        Ok((Some(grad.clone()), Some((grad * slope)?)))
    }
}

/// Zero-pads the last two axes of `(B, C, H, W)` up to multiples of `stride` (a backbone's
/// input, so every halving divides evenly); [`crop_to`] undoes it on the output.
pub fn pad_to_multiple(x: &Tensor, stride: usize) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    let (ph, pw) = (h.div_ceil(stride) * stride, w.div_ceil(stride) * stride);
    if (ph, pw) == (h, w) {
        return Ok(x.clone());
    }
    x.pad_with_zeros(2, 0, ph - h)?.pad_with_zeros(3, 0, pw - w)
}

/// The top-left `h × w` of the last two axes.
pub fn crop_to(x: &Tensor, h: usize, w: usize) -> Result<Tensor> {
    let (_, _, xh, xw) = x.dims4()?;
    if (xh, xw) == (h, w) {
        return Ok(x.clone());
    }
    x.narrow(2, 0, h)?.narrow(3, 0, w)
}

/// Backpropagates Q at pixel (20, 30) of the first map and asserts that each named variable
/// of `vm` gets a non-zero gradient (tests of a backbone's wiring).
#[cfg(test)]
pub(crate) fn assert_gradients_reach(q: &Tensor, vm: &candle_nn::VarMap, names: &[&str]) {
    use candle_core::IndexOp;
    let grads = q.i((0, 0, 20, 30)).unwrap().backward().unwrap();
    let data = vm.data().lock().unwrap();
    for name in names {
        let g = grads.get(data[*name].as_tensor()).expect(name);
        let norm = g
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(norm > 0.0, "{name} gets no gradient");
    }
}

/// Fresh variables on the CPU in f32, and a builder that creates a network's weights in them
/// (tests).
#[cfg(test)]
pub(crate) fn cpu_vars() -> (candle_nn::VarMap, candle_nn::VarBuilder<'static>) {
    let vm = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    (vm, vb)
}

/// A batch norm over `c` channels with random γ, β and running statistics (variances
/// 0.5–1.5), and its γ and β as variables (tests).
#[cfg(test)]
pub(crate) fn random_batch_norm(
    c: usize,
    dev: &Device,
) -> (candle_nn::BatchNorm, candle_core::Var, candle_core::Var) {
    let var = |t: Tensor| candle_core::Var::from_tensor(&t).unwrap();
    let gamma = var(Tensor::randn(1f32, 0.3, c, dev).unwrap());
    let beta = var(Tensor::randn(0f32, 0.3, c, dev).unwrap());
    let mean = Tensor::randn(0f32, 0.1, c, dev).unwrap();
    let variance = (Tensor::rand(0f32, 1.0, c, dev).unwrap() + 0.5).unwrap();
    let bn = candle_nn::BatchNorm::new_with_momentum(
        c,
        mean,
        variance,
        gamma.as_tensor().clone(),
        beta.as_tensor().clone(),
        1e-5,
        0.1,
    )
    .unwrap();
    (bn, gamma, beta)
}

/// Largest absolute difference of two tensors (tests).
#[cfg(test)]
pub(crate) fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// The 4 neighbours and weights of bilinear sampling at fractional (row, col) in an
/// `rows × cols` grid, or `None` when the point lies outside `[0, rows−1] × [0, cols−1]`.
pub fn bilinear_taps(rows: usize, cols: usize, r: f64, c: f64) -> Option<[(usize, f32); 4]> {
    let eps = 1e-9;
    if !(r >= -eps && c >= -eps && r <= rows as f64 - 1.0 + eps && c <= cols as f64 - 1.0 + eps) {
        return None;
    }
    let r = r.clamp(0.0, rows as f64 - 1.0);
    let c = c.clamp(0.0, cols as f64 - 1.0);
    let (r0, c0) = (r.floor() as usize, c.floor() as usize);
    let (r1, c1) = ((r0 + 1).min(rows - 1), (c0 + 1).min(cols - 1));
    let (fr, fc) = ((r - r0 as f64) as f32, (c - c0 as f64) as f32);
    Some([
        (r0 * cols + c0, (1.0 - fr) * (1.0 - fc)),
        (r0 * cols + c1, (1.0 - fr) * fc),
        (r1 * cols + c0, fr * (1.0 - fc)),
        (r1 * cols + c1, fr * fc),
    ])
}

/// Differentiable bilinear sample of `map` (any shape whose last two dims are rows × cols,
/// leading dims of size 1) at the given taps: a scalar tensor of shape `(1,)`.
pub fn sample_taps(map: &Tensor, taps: &[(usize, f32); 4]) -> Result<Tensor> {
    let dev = map.device();
    let flat = map.flatten_all()?;
    let idx: Vec<u32> = taps.iter().map(|t| t.0 as u32).collect();
    let w: Vec<f32> = taps.iter().map(|t| t.1).collect();
    let idx = Tensor::from_vec(idx, 4, dev)?;
    let w = Tensor::from_vec(w, 4, dev)?.to_dtype(map.dtype())?;
    (flat.index_select(&idx, 0)? * w)?.sum_keepdim(0)
}

/// Huber (smooth-L1, δ = 1) loss between a prediction tensor and a constant target, as
/// PyTorch's `SmoothL1Loss` (mean over elements).
pub fn huber_loss(pred: &Tensor, target: f32) -> Result<Tensor> {
    let diff = (pred - target as f64)?;
    let abs = diff.abs()?;
    let small = abs.lt(1.0)?.to_dtype(pred.dtype())?;
    // 0.5·d² where |d| < 1, |d| − 0.5 elsewhere; the mask has no gradient.
    let quad = (diff.sqr()? * 0.5)?;
    let lin = (abs - 0.5)?;
    let one = Tensor::ones_like(&small)?;
    let loss = ((quad * &small)? + (lin * (one - &small)?)?)?;
    loss.mean_all()
}

/// A CPU tensor of f32 values with shape `shape`.
pub fn cpu_tensor(values: Vec<f32>, shape: &[usize]) -> Result<Tensor> {
    Tensor::from_vec(values, shape, &Device::Cpu)
}

/// Converts a tensor to a flat `Vec<f32>`.
pub fn to_vec_f32(t: &Tensor) -> Result<Vec<f32>> {
    t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    fn det_values(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
            })
            .collect()
    }

    /// Checks d f / d x from candle's backward against central finite differences (f64).
    fn check_grad(f: impl Fn(&Tensor) -> Result<Tensor>, shape: &[usize]) {
        let n: usize = shape.iter().product();
        let x0 = det_values(n, 3);
        let var =
            Var::from_tensor(&Tensor::from_vec(x0.clone(), shape, &Device::Cpu).unwrap()).unwrap();
        let y = f(var.as_tensor()).unwrap();
        // A fixed random projection turns the output into a scalar.
        let proj =
            Tensor::from_vec(det_values(y.elem_count(), 9), y.shape(), &Device::Cpu).unwrap();
        let loss = (y * &proj).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        let g = grads
            .get(&var)
            .expect("gradient exists")
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        let h = 1e-6;
        let eval = |x: &[f64]| -> f64 {
            let t = Tensor::from_vec(x.to_vec(), shape, &Device::Cpu).unwrap();
            (f(&t).unwrap() * &proj)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f64>()
                .unwrap()
        };
        for i in 0..n {
            let mut xp = x0.clone();
            xp[i] += h;
            let mut xm = x0.clone();
            xm[i] -= h;
            let fd = (eval(&xp) - eval(&xm)) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                "element {i}: fd {fd} vs backward {}",
                g[i]
            );
        }
    }

    #[test]
    fn interpolation_rows_sum_to_one_and_match_pytorch_edges() {
        let m = interpolation_matrix(4, 16);
        for r in 0..16 {
            let s: f32 = m[r * 4..r * 4 + 4].iter().sum();
            assert!((s - 1.0).abs() < 1e-6);
        }
        // align_corners=False: output 0 and 1 copy input 0 (src clamps to 0), output 2 is
        // src = 2.5/4 − 0.5 = 0.125.
        assert_eq!(&m[0..4], &[1.0, 0.0, 0.0, 0.0]);
        assert!((m[2 * 4] - 0.875).abs() < 1e-6 && (m[2 * 4 + 1] - 0.125).abs() < 1e-6);
    }

    #[test]
    fn upsample_matches_candle_forward() {
        let x = Tensor::from_vec(det_values(2 * 3 * 5 * 7, 1), (2, 3, 5, 7), &Device::Cpu)
            .unwrap()
            .to_dtype(DType::F32)
            .unwrap();
        let ours = upsample_bilinear(&x, 40, 56).unwrap();
        let theirs = x.upsample_bilinear2d(40, 56, false).unwrap();
        let d = max_abs_diff(&ours, &theirs);
        assert!(d < 1e-5, "max difference {d}");
    }

    #[test]
    fn upsample_gradient_matches_finite_differences() {
        check_grad(|x| upsample_bilinear(x, 12, 9), &[2, 1, 3, 4]);
    }

    #[test]
    fn sample_taps_gradient_matches_finite_differences() {
        let taps = bilinear_taps(5, 6, 2.3, 4.6).unwrap();
        check_grad(|x| sample_taps(x, &taps), &[1, 1, 5, 6]);
        assert!(bilinear_taps(5, 6, 4.1, 1.0).is_none());
        assert!(bilinear_taps(5, 6, 4.0, 5.0).is_some());
    }

    #[test]
    fn add_relu_matches_candles_add_then_relu_in_values_and_gradients() {
        let dev = Device::Cpu;
        // Larger than one work chunk, and a small one.
        for shape in [(2usize, 32usize, 28usize, 28usize), (1, 3, 5, 7)] {
            let a = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, shape, &dev).unwrap())
                .unwrap();
            let b = candle_core::Var::from_tensor(&Tensor::randn(0f32, 1.0, shape, &dev).unwrap())
                .unwrap();
            let ours = add_relu(a.as_tensor(), b.as_tensor()).unwrap();
            let theirs = (a.as_tensor() + b.as_tensor()).unwrap().relu().unwrap();
            assert!(max_abs_diff(&ours, &theirs) <= 1e-6);
            let probe = Tensor::randn(0f32, 1.0, shape, &dev).unwrap();
            let g1 = (&ours * &probe)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let g2 = (&theirs * &probe)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            for v in [&a, &b] {
                let (x, y) = (
                    g1.get(v.as_tensor()).unwrap(),
                    g2.get(v.as_tensor()).unwrap(),
                );
                assert!(max_abs_diff(x, y) <= 1e-6);
            }
        }
    }

    #[test]
    fn add_bounded_matches_candles_tanh_scale_add_in_values_and_gradients() {
        let dev = Device::Cpu;
        for shape in [(2usize, 1usize, 130usize, 131usize), (1, 1, 5, 7)] {
            let q = Var::from_tensor(&Tensor::randn(0f32, 1.0, shape, &dev).unwrap()).unwrap();
            let raw = Var::from_tensor(&Tensor::randn(0f32, 2.0, shape, &dev).unwrap()).unwrap();
            let probe = Tensor::randn(0f32, 1.0, shape, &dev).unwrap();
            let run = || add_bounded(q.as_tensor(), raw.as_tensor(), 0.1).unwrap();
            let (ours, theirs) = (run(), crate::conv::with_candle_reference(run));
            assert!(max_abs_diff(&ours, &theirs) <= 1e-6);
            let grads = |y: &Tensor| (y * &probe).unwrap().sum_all().unwrap().backward().unwrap();
            let (g1, g2) = (grads(&ours), grads(&theirs));
            for v in [&q, &raw] {
                let (x, y) = (
                    g1.get(v.as_tensor()).unwrap(),
                    g2.get(v.as_tensor()).unwrap(),
                );
                assert!(max_abs_diff(x, y) <= 1e-6);
            }
        }
    }

    #[test]
    fn huber_is_quadratic_then_linear_with_right_gradient() {
        for (p, t, want) in [(0.3f64, 0.8f32, 0.125f64), (3.0, 0.5, 2.0)] {
            let l = huber_loss(&Tensor::new(&[p], &Device::Cpu).unwrap(), t).unwrap();
            let got = l.to_scalar::<f64>().unwrap();
            assert!(
                (got - want).abs() < 1e-6,
                "loss({p}, {t}) = {got}, want {want}"
            );
        }
        check_grad(|x| huber_loss(x, 0.1).map(|l| l.reshape(1).unwrap()), &[3]);
    }
}
