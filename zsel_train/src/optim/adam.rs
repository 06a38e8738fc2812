//! Adam (PyTorch's update rule, no weight decay) over named variables, with its moment estimates
//! and step count exportable as tensors so a checkpoint restores the optimiser exactly.

use std::collections::HashMap;

use anyhow::{bail, Context, Result};
use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

/// Adam hyper-parameters (the official ZER config: lr 2.5e-4, eps 1e-5).
#[derive(Clone, Copy, Debug)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 2.5e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

struct Slot {
    name: String,
    var: Var,
    m: Tensor,
    v: Tensor,
}

/// The optimiser; variables are identified by name so saved state maps back after a restart.
pub struct Adam {
    config: AdamConfig,
    slots: Vec<Slot>,
    steps: u64,
}

/// Prefix of the moment tensors in a saved state: `<prefix>m.<var>`, `<prefix>v.<var>`.
const STEPS_KEY: &str = "steps";

impl Adam {
    /// An optimiser over `vars` (name, variable), moments zero.
    pub fn new(vars: Vec<(String, Var)>, config: AdamConfig) -> Result<Self> {
        let mut slots = Vec::with_capacity(vars.len());
        for (name, var) in vars {
            let m = var.as_tensor().zeros_like()?;
            let v = var.as_tensor().zeros_like()?;
            slots.push(Slot { name, var, m, v });
        }
        slots.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Adam {
            config,
            slots,
            steps: 0,
        })
    }

    /// The optimised variables, name-sorted.
    pub fn vars(&self) -> Vec<Var> {
        self.slots.iter().map(|s| s.var.clone()).collect()
    }

    /// Updates taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Changes the learning rate (for schedules).
    pub fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// One Adam update from `grads`; variables without a gradient are left as they are.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.steps += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.config;
        let bc1 = 1.0 - beta1.powi(self.steps as i32);
        let bc2 = 1.0 - beta2.powi(self.steps as i32);
        for slot in &mut self.slots {
            let Some(g) = grads.get(slot.var.as_tensor()) else {
                continue;
            };
            slot.m = ((&slot.m * beta1)? + (g * (1.0 - beta1))?)?;
            slot.v = ((&slot.v * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let denom = ((&slot.v / bc2)?.sqrt()? + eps)?;
            let update = ((&slot.m / denom)? * (lr / bc1))?;
            slot.var.set(&(slot.var.as_tensor() - update)?)?;
        }
        Ok(())
    }

    /// The state as named tensors (`<prefix>m.<var>`, `<prefix>v.<var>`, `<prefix>steps`).
    pub fn state_tensors(&self, prefix: &str) -> Result<Vec<(String, Tensor)>> {
        let mut out = Vec::with_capacity(2 * self.slots.len() + 1);
        for s in &self.slots {
            out.push((format!("{prefix}m.{}", s.name), s.m.clone()));
            out.push((format!("{prefix}v.{}", s.name), s.v.clone()));
        }
        let dev = self
            .slots
            .first()
            .map(|s| s.m.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        out.push((
            format!("{prefix}{STEPS_KEY}"),
            Tensor::new(&[self.steps as f64], &dev)?,
        ));
        Ok(out)
    }

    /// Restores state saved by `state_tensors` with the same prefix; every variable must have
    /// moments of its own shape, else an error names the variable.
    pub fn load_state(&mut self, tensors: &HashMap<String, Tensor>, prefix: &str) -> Result<()> {
        let steps_key = format!("{prefix}{STEPS_KEY}");
        let steps = tensors
            .get(&steps_key)
            .with_context(|| format!("optimizer state lacks {steps_key}"))?;
        let steps: Vec<f64> = steps.to_dtype(candle_core::DType::F64)?.to_vec1()?;
        for slot in &mut self.slots {
            for (kind, dst) in [("m", &mut slot.m), ("v", &mut slot.v)] {
                let key = format!("{prefix}{kind}.{}", slot.name);
                let t = tensors
                    .get(&key)
                    .with_context(|| format!("optimizer state lacks {key}"))?;
                if t.dims() != slot.var.dims() {
                    bail!(
                        "optimizer state {key} has shape {:?}, variable has {:?}",
                        t.dims(),
                        slot.var.dims()
                    );
                }
                *dst = t.to_dtype(slot.var.dtype())?;
            }
        }
        self.steps = steps.first().copied().unwrap_or(0.0) as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::Optimizer;

    fn quadratic_loss(a: &Var) -> Tensor {
        let target = Tensor::new(&[1.0f32, -2.0, 0.5], &Device::Cpu).unwrap();
        (a.as_tensor() - target)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
    }

    #[test]
    fn matches_candle_adamw_without_weight_decay() {
        let init = [0.3f32, 0.1, -0.7];
        let a = Var::new(&init, &Device::Cpu).unwrap();
        let b = Var::new(&init, &Device::Cpu).unwrap();
        let cfg = AdamConfig {
            lr: 0.05,
            ..Default::default()
        };
        let mut ours = Adam::new(vec![("a".into(), a.clone())], cfg).unwrap();
        let mut theirs = candle_nn::AdamW::new(
            vec![b.clone()],
            candle_nn::ParamsAdamW {
                lr: 0.05,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-5,
                weight_decay: 0.0,
            },
        )
        .unwrap();
        for _ in 0..20 {
            ours.step(&quadratic_loss(&a).backward().unwrap()).unwrap();
            theirs
                .step(&quadratic_loss(&b).backward().unwrap())
                .unwrap();
        }
        let va: Vec<f32> = a.as_tensor().to_vec1().unwrap();
        let vb: Vec<f32> = b.as_tensor().to_vec1().unwrap();
        for (x, y) in va.iter().zip(&vb) {
            assert!((x - y).abs() < 1e-5, "{va:?} vs {vb:?}");
        }
        assert!(
            va.iter().zip(init).all(|(x, i)| (x - i).abs() > 0.1),
            "it moved"
        );
    }

    #[test]
    fn saved_state_resumes_identically() {
        let cfg = AdamConfig {
            lr: 0.05,
            ..Default::default()
        };
        let a = Var::new(&[0.3f32, 0.1, -0.7], &Device::Cpu).unwrap();
        let mut opt = Adam::new(vec![("a".into(), a.clone())], cfg).unwrap();
        for _ in 0..5 {
            opt.step(&quadratic_loss(&a).backward().unwrap()).unwrap();
        }
        let state: HashMap<String, Tensor> =
            opt.state_tensors("adam.").unwrap().into_iter().collect();
        let b = Var::from_tensor(a.as_tensor()).unwrap();
        let mut resumed = Adam::new(vec![("a".into(), b.clone())], cfg).unwrap();
        resumed.load_state(&state, "adam.").unwrap();
        assert_eq!(resumed.steps(), 5);
        for _ in 0..5 {
            opt.step(&quadratic_loss(&a).backward().unwrap()).unwrap();
            resumed
                .step(&quadratic_loss(&b).backward().unwrap())
                .unwrap();
        }
        let va: Vec<f32> = a.as_tensor().to_vec1().unwrap();
        let vb: Vec<f32> = b.as_tensor().to_vec1().unwrap();
        assert_eq!(va, vb);
    }

    #[test]
    fn missing_or_misshaped_state_is_an_error() {
        let a = Var::new(&[0.0f32; 3], &Device::Cpu).unwrap();
        let mut opt = Adam::new(vec![("a".into(), a)], AdamConfig::default()).unwrap();
        let mut state: HashMap<String, Tensor> = HashMap::new();
        assert!(opt
            .load_state(&state, "adam.")
            .unwrap_err()
            .to_string()
            .contains("adam.steps"));
        state.insert(
            "adam.steps".into(),
            Tensor::new(&[1.0f64], &Device::Cpu).unwrap(),
        );
        state.insert(
            "adam.m.a".into(),
            Tensor::zeros(2, candle_core::DType::F32, &Device::Cpu).unwrap(),
        );
        let err = opt.load_state(&state, "adam.").unwrap_err().to_string();
        assert!(err.contains("adam.m.a") && err.contains("shape"), "{err}");
    }
}
