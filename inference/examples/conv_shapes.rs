//! Times candle conv2d at the light network's shapes (batch 16).
use std::time::Instant;

use candle_core::{Device, Tensor};

fn time(name: &str, f: impl Fn() -> candle_core::Result<Tensor>) -> candle_core::Result<()> {
    f()?;
    let n = 5;
    let t = Instant::now();
    for _ in 0..n {
        f()?;
    }
    println!(
        "{name}: {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
    Ok(())
}

fn main() -> candle_core::Result<()> {
    let d = Device::Cpu;
    let x = Tensor::randn(0f32, 1.0, (16, 4, 224, 224), &d)?;
    let k = Tensor::randn(0f32, 1.0, (16, 4, 4, 4), &d)?;
    time("stem 4x4/4 4->16", || x.conv2d(&k, 0, 4, 1, 1))?;
    time("patchify permute copy", || {
        x.reshape((16, 4, 56, 4, 56, 4))?
            .permute(vec![0, 2, 4, 1, 3, 5])?
            .contiguous()
    })?;
    let p = x
        .reshape((16, 4, 56, 4, 56, 4))?
        .permute(vec![0, 2, 4, 1, 3, 5])?
        .contiguous()?
        .reshape((16 * 56 * 56, 64))?;
    let w = Tensor::randn(0f32, 1.0, (16, 64), &d)?;
    time("patchify matmul", || p.matmul(&w.t()?))?;
    let y = p.matmul(&w.t()?)?;
    time("nhwc->nchw copy", || {
        y.reshape((16, 56, 56, 16))?
            .permute((0, 3, 1, 2))?
            .contiguous()
    })?;
    let x56 = Tensor::randn(0f32, 1.0, (16, 16, 56, 56), &d)?;
    let k3 = Tensor::randn(0f32, 1.0, (16, 16, 3, 3), &d)?;
    time("3x3 16->16 @56", || x56.conv2d(&k3, 1, 1, 1, 1))?;
    let kd = Tensor::randn(0f32, 1.0, (32, 16, 3, 3), &d)?;
    time("3x3/2 16->32 @56", || x56.conv2d(&kd, 1, 2, 1, 1))?;
    let x28 = Tensor::randn(0f32, 1.0, (16, 32, 28, 28), &d)?;
    let k28 = Tensor::randn(0f32, 1.0, (32, 32, 3, 3), &d)?;
    time("3x3 32->32 @28", || x28.conv2d(&k28, 1, 1, 1, 1))?;
    let x28b = Tensor::randn(0f32, 1.0, (16, 48, 28, 28), &d)?;
    let k28b = Tensor::randn(0f32, 1.0, (48, 48, 3, 3), &d)?;
    time("3x3 48->48 @28", || x28b.conv2d(&k28b, 1, 1, 1, 1))?;
    let k1 = Tensor::randn(0f32, 1.0, (32, 32, 1, 1), &d)?;
    time("1x1 32->32 @28", || x28.conv2d(&k1, 0, 1, 1, 1))?;
    time("relu @56x16", || x56.relu())?;
    time("bcast mul @56x16", || {
        x56.broadcast_mul(&Tensor::ones((1, 16, 1, 1), candle_core::DType::F32, &d)?)
    })?;
    let q = Tensor::randn(0f32, 1.0, (16, 1, 28, 28), &d)?;
    time("upsample x8", || {
        inference::ops::upsample_bilinear(&q, 224, 224)
    })?;
    Ok(())
}
