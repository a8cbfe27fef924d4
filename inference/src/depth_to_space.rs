//! The 2×2 depth-to-space reshape of the decoders' "unpatch" (`(B, 4·C, h, w)` →
//! `(B, C, 2h, 2w)`) and its inverse, as custom ops: each output row is two input rows
//! interleaved, split over the cores by planes. candle's permute-then-`contiguous` walks a
//! six-axis strided index per element; at the refine decoder's sizes (16 views of 160 × 160 ×
//! 8 and 320 × 320) that was a sixth of a forward pass. Under
//! [`crate::conv::with_candle_reference`] the permute is used, the reference the ops are tested
//! against.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use crate::ops::contiguous_f32;

/// `(B, 4·C, h, w)` → `(B, C, 2h, 2w)`; channel `4c + 2·dy + dx` lands at `(2y + dy, 2x + dx)`,
/// the inverse of a 2×2 stride-2 convolution's im2col layout. Differentiable.
pub fn depth_to_space2(x: &Tensor) -> Result<Tensor> {
    let (_, c4, _, _) = x.dims4()?;
    if c4 % 4 != 0 {
        candle_core::bail!("depth_to_space2: {c4} channels is not a multiple of 4");
    }
    if x.dtype() != DType::F32 || crate::conv::is_candle_reference() {
        return depth_to_space2_permuted(x);
    }
    x.contiguous()?.apply_op1(DepthToSpace2)
}

/// [`depth_to_space2`] as candle ops (reshape, permute, copy).
fn depth_to_space2_permuted(x: &Tensor) -> Result<Tensor> {
    let (b, c4, h, w) = x.dims4()?;
    let c = c4 / 4;
    x.reshape((b, c, 2, 2, h, w))?
        .permute(vec![0, 1, 4, 2, 5, 3])?
        .contiguous()?
        .reshape((b, c, 2 * h, 2 * w))
}

struct DepthToSpace2;

impl CustomOp1 for DepthToSpace2 {
    fn name(&self) -> &'static str {
        "qpick-depth-to-space2"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, "depth_to_space2", "input")?;
        let (b, c4, h, w) = l.shape().dims4()?;
        let c = c4 / 4;
        let mut out = vec![0f32; x.len()];
        let (plane_in, plane_out) = (h * w, 4 * h * w);
        out.par_chunks_mut(plane_out)
            .enumerate()
            .for_each(|(plane, dst)| {
                let src = &x[plane * 4 * plane_in..][..4 * plane_in];
                for y in 0..h {
                    for dy in 0..2 {
                        let row = &mut dst[(2 * y + dy) * 2 * w..][..2 * w];
                        let left = &src[(2 * dy) * plane_in + y * w..][..w];
                        let right = &src[(2 * dy + 1) * plane_in + y * w..][..w];
                        for ((pair, &a), &b) in row.chunks_exact_mut(2).zip(left).zip(right) {
                            pair[0] = a;
                            pair[1] = b;
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, c, 2 * h, 2 * w))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(space_to_depth2(grad)?))
    }
}

/// `(B, C, 2h, 2w)` → `(B, 4·C, h, w)`, the inverse of [`depth_to_space2`] (its gradient).
pub fn space_to_depth2(x: &Tensor) -> Result<Tensor> {
    let (_, _, h2, w2) = x.dims4()?;
    if h2 % 2 != 0 || w2 % 2 != 0 {
        candle_core::bail!("space_to_depth2: {h2}×{w2} is not even");
    }
    x.contiguous()?.apply_op1(SpaceToDepth2)
}

struct SpaceToDepth2;

impl CustomOp1 for SpaceToDepth2 {
    fn name(&self) -> &'static str {
        "qpick-space-to-depth2"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(s, l, "space_to_depth2", "input")?;
        let (b, c, h2, w2) = l.shape().dims4()?;
        let (h, w) = (h2 / 2, w2 / 2);
        let mut out = vec![0f32; x.len()];
        let (plane_out, plane_in) = (h * w, h2 * w2);
        out.par_chunks_mut(4 * plane_out)
            .enumerate()
            .for_each(|(plane, dst)| {
                let src = &x[plane * plane_in..][..plane_in];
                for y in 0..h {
                    for dy in 0..2 {
                        let row = &src[(2 * y + dy) * w2..][..w2];
                        let (left, rest) = dst[(2 * dy) * plane_out..].split_at_mut(plane_out);
                        let left = &mut left[y * w..][..w];
                        let right = &mut rest[y * w..][..w];
                        for ((pair, a), b) in row.chunks_exact(2).zip(left).zip(right) {
                            *a = pair[0];
                            *b = pair[1];
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, 4 * c, h, w))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(depth_to_space2(grad)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::with_candle_reference;
    use crate::ops::max_abs_diff;
    use candle_core::{Device, Var};

    #[test]
    fn the_op_moves_every_value_where_the_permute_does_and_back() {
        for (b, c4, h, w) in [(2, 12, 3, 4), (1, 4, 5, 7), (3, 8, 1, 1)] {
            let x = Tensor::randn(0f32, 1.0, (b, c4, h, w), &Device::Cpu).unwrap();
            let fast = depth_to_space2(&x).unwrap();
            let reference = with_candle_reference(|| depth_to_space2(&x)).unwrap();
            assert_eq!(fast.dims(), &[b, c4 / 4, 2 * h, 2 * w]);
            assert_eq!(max_abs_diff(&fast, &reference), 0.0, "{:?}", x.dims());
            assert_eq!(max_abs_diff(&space_to_depth2(&fast).unwrap(), &x), 0.0);
        }
        assert!(
            depth_to_space2(&Tensor::zeros((1, 6, 2, 2), DType::F32, &Device::Cpu).unwrap())
                .is_err()
        );
    }

    #[test]
    fn gradients_match_the_permute_s() {
        let x = Var::randn(0f32, 1.0, (2, 8, 3, 5), &Device::Cpu).unwrap();
        let weights = Tensor::randn(0f32, 1.0, (2, 2, 6, 10), &Device::Cpu).unwrap();
        let grad_of = |reference: bool| {
            let run = || {
                (depth_to_space2(x.as_tensor()).unwrap() * &weights)
                    .unwrap()
                    .sum_all()
            };
            let loss = match reference {
                true => with_candle_reference(run),
                false => run(),
            }
            .unwrap();
            loss.backward().unwrap().get(x.as_tensor()).unwrap().clone()
        };
        assert_eq!(max_abs_diff(&grad_of(false), &grad_of(true)), 0.0);
    }
}
