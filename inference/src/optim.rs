//! SGD with momentum and weight decay, PyTorch semantics (candle's `SGD` has neither):
//! `g = ∇w + λ·w`, `b = μ·b + g` (b = g on the first step), `w ← w − η·b`.
//!
//! Built, as candle's `Optimizer`s are, from the list of variables it trains (named, so that
//! momentum buffers can be checkpointed by name): it knows nothing of the model.

use std::collections::HashMap;

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};

/// The optimiser's hyper-parameters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SgdParams {
    pub learning_rate: f64,
    pub momentum: f64,
    pub weight_decay: f64,
}

#[derive(Debug, Clone)]
pub struct SgdMomentum {
    /// The trainable variables, by name.
    pub vars: Vec<(String, Var)>,
    pub learning_rate: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Momentum buffer per variable name.
    pub buffers: HashMap<String, Tensor>,
    /// Steps taken.
    pub steps: u64,
}

impl SgdMomentum {
    pub fn new(vars: Vec<(String, Var)>, params: SgdParams) -> Self {
        Self {
            vars,
            learning_rate: params.learning_rate,
            momentum: params.momentum,
            weight_decay: params.weight_decay,
            buffers: HashMap::new(),
            steps: 0,
        }
    }

    pub fn learning_rate(&self) -> f64 {
        self.learning_rate
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.learning_rate = lr;
    }

    /// Updates every variable that has a gradient.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        for (name, var) in &self.vars {
            let Some(grad) = grads.get(var.as_tensor()) else {
                continue;
            };
            let w = var.as_tensor();
            let g = if self.weight_decay != 0.0 {
                (grad + (w * self.weight_decay)?)?
            } else {
                grad.clone()
            };
            // Detached: a buffer that kept its op graph would chain every step's gradient
            // (and through it that step's activations) into memory for the whole run.
            let buf = match self.buffers.get(name) {
                Some(b) if self.momentum != 0.0 => ((b * self.momentum)? + &g)?,
                _ => g,
            }
            .detach();
            var.set(&(w - (&buf * self.learning_rate)?)?)?;
            self.buffers.insert(name.clone(), buf);
        }
        self.steps += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn matches_hand_computed_pytorch_sgd() {
        // f(w) = w² → ∇ = 2w. lr 0.1, μ 0.9, λ 0.01, w0 = 1.
        let var = Var::new(&[1.0f32], &Device::Cpu).unwrap();
        let vars = vec![("w".to_string(), var.clone())];
        let mut opt = SgdMomentum::new(
            vars,
            SgdParams {
                learning_rate: 0.1,
                momentum: 0.9,
                weight_decay: 0.01,
            },
        );
        let (mut w, mut b) = (1.0f64, 0.0f64);
        for step in 0..3 {
            let loss = var.as_tensor().sqr().unwrap().sum_all().unwrap();
            opt.step(&loss.backward().unwrap()).unwrap();
            let g = 2.0 * w + 0.01 * w;
            b = if step == 0 { g } else { 0.9 * b + g };
            w -= 0.1 * b;
            let got = var.as_tensor().to_vec1::<f32>().unwrap()[0] as f64;
            assert!((got - w).abs() < 1e-6, "step {step}: {got} vs {w}");
        }
        assert_eq!(opt.steps, 3);
    }
}
