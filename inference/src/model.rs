//! The Q-model: a backbone behind [`QNetwork`], its weights, the rotations, input
//! normalisation, all-rotation inference, and one Q-learning update.

use std::collections::HashMap;

use candle_core::{DType, Device, Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use ipc_types::config::{Backbone, ModelConfig};

use crate::backbone::{normalise_color, normalise_depth, QNetwork};
use crate::light::{LightQNet, LightSize};
use crate::ops::{huber_loss, sample_taps, to_vec_f32};
use crate::optim::SgdMomentum;
use rayon::prelude::*;

use crate::rotation::{Rotations, INVALID_Q};
use crate::unet::{UnetQNet, UnetSize};

/// An owned heightmap (the learner keeps these) and a borrowed one (as it travels on the bus):
/// the contract's types.
pub use ipc_types::messages::{HeightmapImage as HeightmapData, HeightmapRef};

/// Q-maps of every primitive and rotation in the unrotated heightmap frame,
/// `primitive × rotation × row × col` (primitive 0 is the grasp; a push head adds
/// [`ipc_types::messages::primitive::PUSH`] and `PUSH_BACK`); pixels a rotation cannot see
/// hold [`INVALID_Q`].
#[derive(Debug, Clone, PartialEq)]
pub struct QMaps {
    pub num_primitives: usize,
    pub num_rotations: usize,
    pub rows: usize,
    pub cols: usize,
    pub values: Vec<f32>,
}

/// The best action of a set of Q-maps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestAction {
    pub primitive: usize,
    pub rotation: usize,
    pub row: usize,
    pub col: usize,
    pub q: f32,
}

impl QMaps {
    pub fn get(&self, primitive: usize, rotation: usize, row: usize, col: usize) -> f32 {
        self.values
            [((primitive * self.num_rotations + rotation) * self.rows + row) * self.cols + col]
    }

    /// The maps of one primitive, `rotation × row × col`.
    pub fn primitive_maps(&self, primitive: usize) -> &[f32] {
        let n = self.num_rotations * self.rows * self.cols;
        &self.values[primitive * n..(primitive + 1) * n]
    }

    /// The best valid action over every primitive; `None` if nothing is valid.
    pub fn best(&self) -> Option<BestAction> {
        self.best_in(0..self.num_primitives)
    }

    /// The best valid action over the given primitives.
    pub fn best_in(&self, primitives: std::ops::Range<usize>) -> Option<BestAction> {
        let n = self.rows * self.cols;
        let per = self.num_rotations * n;
        let mut best: Option<(usize, f32)> = None;
        for p in primitives {
            for (k, &v) in self.primitive_maps(p).iter().enumerate() {
                if v.is_finite() && best.is_none_or(|(_, b)| v > b) {
                    best = Some((p * per + k, v));
                }
            }
        }
        best.map(|(k, q)| BestAction {
            primitive: k / per,
            rotation: (k % per) / n,
            row: (k % n) / self.cols,
            col: k % self.cols,
            q,
        })
    }
}

/// SplitMix64: a tiny PRNG whose whole state is one `u64` (saved in checkpoints).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn normal(&mut self) -> f64 {
        let u1 = self.next_f64().max(1e-300);
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Result of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    pub loss: f32,
    /// Q at the executed pixel before the update (train-mode forward).
    pub predicted: f32,
}

/// Network + weights + rotations.
pub struct QModel {
    pub varmap: VarMap,
    net: Box<dyn QNetwork>,
    pub rotations: Rotations,
    pub backbone: Backbone,
    pub use_depth: bool,
    /// Output channels: 1 (grasp) or 3 (grasp, push, push back).
    pub num_primitives: usize,
}

/// Builds the backbone named in the config on `vb`.
pub fn build_backbone(config: &ModelConfig, vb: VarBuilder) -> anyhow::Result<Box<dyn QNetwork>> {
    let push = config.push;
    anyhow::ensure!(
        !push
            || matches!(
                config.backbone,
                Backbone::Light | Backbone::Refine | Backbone::RefineBounded
            ),
        "model.push: the push head is built on the light trunk; backbone {:?} has none",
        config.backbone
    );
    match config.backbone {
        Backbone::Light => Ok(Box::new(LightQNet::with_push(
            vb,
            LightSize::default(),
            push,
        )?)),
        Backbone::Unet => Ok(Box::new(UnetQNet::new(vb, UnetSize::default())?)),
        Backbone::Refine => Ok(Box::new(crate::refine::RefineQNet::with_push(
            vb,
            LightSize::default(),
            None,
            push,
        )?)),
        Backbone::RefineBounded => Ok(Box::new(crate::refine::RefineQNet::with_push(
            vb,
            LightSize::default(),
            Some(crate::refine::BOUNDED_CORRECTION),
            push,
        )?)),
        Backbone::Densenet121 => crate::densenet_backbone(vb, config.use_depth),
    }
}

impl QModel {
    /// A fresh model with weights drawn from `config.seed` (Kaiming-normal convolutions,
    /// zero biases, BatchNorm at identity).
    pub fn new(config: &ModelConfig, rows: usize, cols: usize) -> anyhow::Result<Self> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = build_backbone(config, vb)?;
        let model = Self {
            varmap,
            net,
            rotations: if config.pad_rotations {
                Rotations::padded(
                    config.num_rotations as usize,
                    config.rotation_span_deg,
                    rows,
                    cols,
                )
            } else {
                Rotations::new(
                    config.num_rotations as usize,
                    config.rotation_span_deg,
                    rows,
                    cols,
                )
            },
            backbone: config.backbone,
            use_depth: config.use_depth,
            num_primitives: if config.push {
                ipc_types::messages::primitive::WITH_PUSH as usize
            } else {
                1
            },
        };
        model.init_weights(config.seed)?;
        Ok(model)
    }

    fn init_weights(&self, seed: u64) -> Result<()> {
        let mut rng = SplitMix64(seed);
        for (name, var) in self.named_vars() {
            let dims = var.dims().to_vec();
            if dims.len() == 4 && name.ends_with("weight") {
                let fan_in: usize = dims[1..].iter().product();
                let std = (2.0 / fan_in as f64).sqrt();
                let n: usize = dims.iter().product();
                let v: Vec<f32> = (0..n).map(|_| (rng.normal() * std) as f32).collect();
                var.set(&Tensor::from_vec(v, dims.as_slice(), &Device::Cpu)?)?;
            } else if dims.len() == 1 && name.ends_with("bias") {
                var.set(&var.zeros_like()?)?;
            }
        }
        Ok(())
    }

    /// Every variable (weights and BatchNorm statistics), sorted by name.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        let data = self.varmap.data().lock().unwrap_or_else(|p| p.into_inner());
        let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// The variables an optimiser trains: every weight, not the BatchNorm statistics.
    pub fn trainable_vars(&self) -> Vec<(String, Var)> {
        self.named_vars()
            .into_iter()
            .filter(|(n, _)| !is_running_stat(n))
            .collect()
    }

    /// An SGD optimiser over this model's trainable variables.
    pub fn sgd(&self, params: crate::optim::SgdParams) -> SgdMomentum {
        SgdMomentum::new(self.trainable_vars(), params)
    }

    pub fn num_parameters(&self) -> usize {
        self.named_vars()
            .iter()
            .filter(|(n, _)| !is_running_stat(n))
            .map(|(_, v)| v.elem_count())
            .sum()
    }

    pub fn num_rotations(&self) -> usize {
        self.rotations.num_rotations
    }

    /// Normalised pixels `(rows, cols, 4)` of a heightmap: each pixel's R, G, B and depth side
    /// by side (depth 0 when not used), the layout [`Rotations::rotate_input`] gathers from.
    pub fn normalised_pixels(&self, hm: HeightmapRef) -> Vec<f32> {
        let n = hm.rows * hm.cols;
        let mut pixels = vec![0f32; 4 * n];
        let colors = hm.color.chunks_exact(3).take(n);
        for ((px, rgb), &d) in pixels.chunks_exact_mut(4).zip(colors).zip(hm.depth) {
            for ch in 0..3 {
                px[ch] = normalise_color(rgb[ch], ch);
            }
            px[3] = if self.use_depth {
                normalise_depth(d)
            } else {
                0.0
            };
        }
        pixels
    }

    /// Normalised value of an empty cell per channel (what lies outside the rotated view).
    fn fill_values(&self) -> [f32; 4] {
        let d = if self.use_depth {
            normalise_depth(0.0)
        } else {
            0.0
        };
        [
            normalise_color(0, 0),
            normalise_color(0, 1),
            normalise_color(0, 2),
            d,
        ]
    }

    /// The rotated input batch `(len, 4, view_rows, view_cols)` for the given rotations.
    pub fn rotated_batch(&self, pixels: &[f32], indices: &[usize]) -> Result<Tensor> {
        let (rows, cols) = (self.rotations.view_rows, self.rotations.view_cols);
        let per = 4 * rows * cols;
        let mut data = vec![0f32; indices.len() * per];
        let fill = self.fill_values();
        let rot = &self.rotations;
        // The rotations over rayon's pool (the machine's cores); pure gathers, no contention.
        data.par_chunks_mut(per)
            .zip(indices.par_iter())
            .for_each(|(out, &i)| rot.rotate_input(i, pixels, 4, &fill, out));
        Tensor::from_vec(data, (indices.len(), 4, rows, cols), &Device::Cpu)
    }

    /// Raw backbone output for a prepared batch.
    pub fn forward(&self, batch: &Tensor, train: bool) -> Result<Tensor> {
        self.net.forward(batch, train)
    }

    fn check_size(&self, hm: &HeightmapRef) -> anyhow::Result<()> {
        let (r, c) = (self.rotations.rows, self.rotations.cols);
        anyhow::ensure!(
            hm.rows == r && hm.cols == c && hm.color.len() == r * c * 3 && hm.depth.len() == r * c,
            "heightmap is {}×{} ({} colour bytes, {} depths); the model expects {r}×{c}",
            hm.rows,
            hm.cols,
            hm.color.len(),
            hm.depth.len()
        );
        Ok(())
    }

    /// Q-maps of all rotations (one batch, BatchNorm in eval mode), mapped back and masked.
    pub fn infer(&self, hm: HeightmapRef) -> anyhow::Result<QMaps> {
        self.check_size(&hm)?;
        let pixels = self.normalised_pixels(hm);
        let r = self.num_rotations();
        let indices: Vec<usize> = (0..r).collect();
        let batch = self.rotated_batch(&pixels, &indices)?;
        let out = self.forward(&batch, false)?;
        let p = out.dim(1)?;
        anyhow::ensure!(
            p == self.num_primitives,
            "the network gave {p} Q-map channels; the model expects {}",
            self.num_primitives
        );
        let out = to_vec_f32(&out)?;
        let n = hm.rows * hm.cols;
        let v = self.rotations.view_rows * self.rotations.view_cols;
        let mut values = vec![0f32; p * r * n];
        let rot = &self.rotations;
        // Output is rotation-major (rotation, channel, view); the maps primitive-major.
        values.par_chunks_mut(n).enumerate().for_each(|(k, dst)| {
            let (prim, i) = (k / r, k % r);
            let src = (i * p + prim) * v;
            rot.unrotate_map(i, &out[src..src + v], dst)
        });
        Ok(QMaps {
            num_primitives: p,
            num_rotations: r,
            rows: hm.rows,
            cols: hm.cols,
            values,
        })
    }

    /// The differentiable Q of `primitive` at heightmap pixel (row, col) for rotation
    /// `rotation` and, for a grasp with 360° coverage, its twin (ψ + 180°, the same
    /// parallel-jaw grasp): a tensor of shape `(k,)`, k = 1 or 2.
    pub fn q_at(
        &self,
        hm: HeightmapRef,
        primitive: usize,
        rotation: usize,
        row: usize,
        col: usize,
        train: bool,
    ) -> anyhow::Result<Tensor> {
        self.check_size(&hm)?;
        let r = &self.rotations;
        anyhow::ensure!(
            primitive < self.num_primitives
                && rotation < r.num_rotations
                && row < r.rows
                && col < r.cols,
            "action (primitive {primitive}, rotation {rotation}, row {row}, col {col}) is outside \
             {} primitives × {} rotations × {}×{}",
            self.num_primitives,
            r.num_rotations,
            r.rows,
            r.cols
        );
        let mut indices = vec![rotation];
        if primitive == 0 {
            if let Some(t) = self.rotations.twin(rotation) {
                indices.push(t);
            }
        }
        let pixels = self.normalised_pixels(hm);
        let batch = self.rotated_batch(&pixels, &indices)?;
        let out = self.forward(&batch, train)?;
        let mut qs = Vec::new();
        for (b, &i) in indices.iter().enumerate() {
            let taps = self.rotations.taps_for_pixel(i, row, col).ok_or_else(|| {
                anyhow::anyhow!("pixel ({row}, {col}) is outside the view of rotation {i}")
            })?;
            qs.push(sample_taps(&out.get(b)?.get(primitive)?, &taps)?);
        }
        Ok(Tensor::cat(&qs, 0)?)
    }

    /// One Q-learning update: Huber loss between Q of `primitive` at the executed pixel (and
    /// a grasp's twin rotation) and `target`, backward, one optimiser step.
    #[allow(clippy::too_many_arguments)]
    pub fn train_step(
        &self,
        opt: &mut SgdMomentum,
        hm: HeightmapRef,
        primitive: usize,
        rotation: usize,
        row: usize,
        col: usize,
        target: f32,
    ) -> anyhow::Result<StepResult> {
        let q = self.q_at(hm, primitive, rotation, row, col, true)?;
        let predicted = to_vec_f32(&q)?[0];
        let loss = huber_loss(&q, target)?;
        let grads = loss.backward()?;
        opt.step(&grads)?;
        Ok(StepResult {
            loss: loss.to_dtype(DType::F32)?.to_scalar::<f32>()?,
            predicted,
        })
    }

    /// All variable values by name (for checkpoints and comparisons).
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        self.named_vars()
            .into_iter()
            .map(|(k, v)| (k, v.as_tensor().clone()))
            .collect()
    }
}

/// BatchNorm running statistics are state, not parameters: no gradient, no weight decay.
pub fn is_running_stat(name: &str) -> bool {
    name.ends_with("running_mean") || name.ends_with("running_var")
}

/// A stand-in for [`INVALID_Q`] re-exported for consumers of the proposal's Q-maps.
pub const INVALID: f32 = INVALID_Q;
