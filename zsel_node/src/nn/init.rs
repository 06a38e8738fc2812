//! Reproducible initialisation: a `VarBuilder` backend that creates trainable variables in a
//! `VarMap`, drawing each one on the host from a seeded RNG keyed by (seed, tensor name), since
//! candle's CPU RNG cannot be seeded. Keying by name keeps a tensor's values stable when other
//! modules are added or built in a different order.

use candle_core::{bail, DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::{Init, VarBuilder, VarMap};

/// A small, fast, seedable generator (SplitMix64); enough for weight init and action sampling.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller).
    pub fn next_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Draws a tensor of `shape` following `init`, deterministically from (seed, name).
pub fn draw(shape: &Shape, init: Init, seed: u64, name: &str) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed ^ fnv1a(name));
    let n = shape.elem_count();
    let uniform = |rng: &mut SplitMix64, lo: f64, up: f64| (lo + (up - lo) * rng.next_f64()) as f32;
    match init {
        Init::Const(v) => vec![v as f32; n],
        Init::Randn { mean, stdev } => (0..n)
            .map(|_| (mean + stdev * rng.next_normal()) as f32)
            .collect(),
        Init::Uniform { lo, up } => (0..n).map(|_| uniform(&mut rng, lo, up)).collect(),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
            match dist {
                NormalOrUniform::Normal => {
                    (0..n).map(|_| (std * rng.next_normal()) as f32).collect()
                }
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    (0..n).map(|_| uniform(&mut rng, -bound, bound)).collect()
                }
            }
        }
    }
}

/// The `VarBuilder` backend behind [`seeded_var_builder`].
struct SeededVarMap {
    vars: VarMap,
    seed: u64,
}

impl candle_nn::var_builder::SimpleBackend for SeededVarMap {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.vars.data().lock().expect("VarMap lock poisoned");
        if let Some(var) = data.get(name) {
            if var.shape() != &s {
                bail!(
                    "variable {name} requested with shape {s:?} but it exists with {:?}",
                    var.shape()
                )
            }
            return Ok(var.as_tensor().clone());
        }
        let values = Tensor::from_vec(draw(&s, h, self.seed, name), s, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&values)?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, _dev: &Device) -> Result<Tensor> {
        let data = self.vars.data().lock().expect("VarMap lock poisoned");
        match data.get(name) {
            Some(var) => var.as_tensor().to_dtype(dtype),
            None => bail!("no variable named {name}"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.vars
            .data()
            .lock()
            .expect("VarMap lock poisoned")
            .contains_key(name)
    }
}

/// A `VarBuilder` that creates f32 trainable variables in `vars`, initialised reproducibly from
/// `seed`; variables already in `vars` are reused (shape-checked). Train with `vars.all_vars()`.
pub fn seeded_var_builder(vars: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
    VarBuilder::from_backend(
        Box::new(SeededVarMap {
            vars: vars.clone(),
            seed,
        }),
        DType::F32,
        device.clone(),
    )
}

/// A `VarBuilder` over detached copies of `vars` (plain tensors, not variables): nets built
/// from it no longer follow the variables, and the kernels may cache their packed weights, which
/// they never do for variables (the optimiser may change them). For inference and frozen parts.
pub fn frozen_var_builder(vars: &VarMap, device: &Device) -> Result<VarBuilder<'static>> {
    let data = vars.data().lock().expect("VarMap lock poisoned");
    let mut tensors = std::collections::HashMap::with_capacity(data.len());
    for (name, var) in data.iter() {
        tensors.insert(name.clone(), var.as_tensor().detach().copy()?);
    }
    Ok(VarBuilder::from_tensors(tensors, DType::F32, device))
}

/// PyTorch's default Linear/Conv init bound 1/√fan_in, as a uniform `Init`.
pub fn pytorch_uniform(fan_in: usize) -> Init {
    let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// He-normal init for ReLU convolutions (std √2/√fan_in).
pub const KAIMING_RELU: Init = Init::Kaiming {
    dist: NormalOrUniform::Normal,
    fan: candle_nn::init::FanInOut::FanIn,
    non_linearity: candle_nn::init::NonLinearity::ReLU,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_values_different_seed_different_values() -> Result<()> {
        let dev = Device::Cpu;
        let make = |seed| -> Result<Vec<f32>> {
            let vm = VarMap::new();
            let vb = seeded_var_builder(&vm, seed, &dev);
            vb.pp("a")
                .get_with_hints((4, 8), "weight", KAIMING_RELU)?
                .flatten_all()?
                .to_vec1::<f32>()
        };
        assert_eq!(make(7)?, make(7)?);
        assert_ne!(make(7)?, make(8)?);
        Ok(())
    }

    #[test]
    fn init_scales_follow_the_hints() -> Result<()> {
        let shape = Shape::from((256, 64, 3, 3));
        let v = draw(&shape, KAIMING_RELU, 1, "w");
        let var = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() / v.len() as f64;
        let expected = 2.0 / (64.0 * 9.0);
        assert!(
            (var / expected - 1.0).abs() < 0.05,
            "variance {var} vs {expected}"
        );
        let u = draw(&shape, pytorch_uniform(10), 1, "u");
        assert!(u.iter().all(|x| x.abs() <= 1.0 / 10f32.sqrt()));
        Ok(())
    }

    #[test]
    fn reuse_checks_shape() {
        let vm = VarMap::new();
        let vb = seeded_var_builder(&vm, 0, &Device::Cpu);
        vb.get_with_hints((2, 2), "x", Init::Const(0.0)).unwrap();
        let err = vb
            .get_with_hints((3, 2), "x", Init::Const(0.0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("x") && err.contains("[3, 2]"), "{err}");
        assert_eq!(vm.all_vars().len(), 1);
    }
}
