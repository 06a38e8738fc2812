//! A multi-layer GRU with episode-start masking (habitat's RNNStateEncoder): before each step the
//! hidden state of every layer is multiplied by the step's mask, so a 0 starts a fresh episode.
//! Gate layout and tensor names follow PyTorch `nn.GRU` (`weight_ih_l0` rows r, z, n).

use super::init::pytorch_uniform;
use candle_core::{bail, Result, Tensor, D};
use candle_nn::ops::sigmoid;
use candle_nn::VarBuilder;

#[derive(Clone, Debug)]
struct GruLayer {
    w_ih_t: Tensor,
    w_hh_t: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
}

/// A stack of GRU layers of equal hidden size.
#[derive(Clone, Debug)]
pub struct Gru {
    layers: Vec<GruLayer>,
    input_size: usize,
    hidden_size: usize,
}

impl Gru {
    /// Builds `num_layers` layers; init U(±1/√hidden) like PyTorch.
    pub fn new(
        input_size: usize,
        hidden_size: usize,
        num_layers: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        if num_layers == 0 || hidden_size == 0 || input_size == 0 {
            bail!("GRU needs positive sizes, got input {input_size}, hidden {hidden_size}, layers {num_layers}")
        }
        let init = pytorch_uniform(hidden_size);
        let mut layers = Vec::with_capacity(num_layers);
        for l in 0..num_layers {
            let inp = if l == 0 { input_size } else { hidden_size };
            let w_ih =
                vb.get_with_hints((3 * hidden_size, inp), &format!("weight_ih_l{l}"), init)?;
            let w_hh = vb.get_with_hints(
                (3 * hidden_size, hidden_size),
                &format!("weight_hh_l{l}"),
                init,
            )?;
            let b_ih = vb.get_with_hints(3 * hidden_size, &format!("bias_ih_l{l}"), init)?;
            let b_hh = vb.get_with_hints(3 * hidden_size, &format!("bias_hh_l{l}"), init)?;
            layers.push(GruLayer {
                w_ih_t: w_ih.t()?,
                w_hh_t: w_hh.t()?,
                b_ih,
                b_hh,
            });
        }
        Ok(Gru {
            layers,
            input_size,
            hidden_size,
        })
    }

    /// Number of layers.
    pub fn num_layers(&self) -> usize {
        self.layers.len()
    }

    /// Hidden size of every layer.
    pub fn hidden_size(&self) -> usize {
        self.hidden_size
    }

    /// A zero hidden state [layers, N, hidden].
    pub fn zero_state(&self, n: usize, device: &candle_core::Device) -> Result<Tensor> {
        Tensor::zeros(
            (self.layers.len(), n, self.hidden_size),
            candle_core::DType::F32,
            device,
        )
    }

    /// Runs a sequence: `x` [T,N,input], `hidden` [layers,N,hidden], `masks` [T,N] (0 = episode
    /// starts at this step) → (outputs of the last layer [T,N,hidden], final hidden state).
    pub fn forward_sequence(
        &self,
        x: &Tensor,
        hidden: &Tensor,
        masks: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let (t, n, inp) = x.dims3()?;
        if inp != self.input_size {
            bail!(
                "GRU input size is {}, got x {:?}",
                self.input_size,
                x.dims()
            )
        }
        let want = [self.layers.len(), n, self.hidden_size];
        if hidden.dims() != want {
            bail!("GRU hidden state must be {want:?}, got {:?}", hidden.dims())
        }
        if masks.dims() != [t, n] {
            bail!("GRU masks must be [T={t}, N={n}], got {:?}", masks.dims())
        }
        let masks = masks.to_dtype(candle_core::DType::F32)?.unsqueeze(2)?; // [T,N,1]
        let h3 = self.hidden_size;
        let mut input = x.clone();
        let mut finals = Vec::with_capacity(self.layers.len());
        for (l, layer) in self.layers.iter().enumerate() {
            // Input projections of all steps at once; only the recurrence is sequential.
            let in_dim = input.dim(2)?;
            let gi = input
                .reshape((t * n, in_dim))?
                .matmul(&layer.w_ih_t)?
                .broadcast_add(&layer.b_ih)?
                .reshape((t, n, 3 * h3))?;
            let mut h = hidden.get(l)?;
            let mut outputs = Vec::with_capacity(t);
            for step in 0..t {
                h = h.broadcast_mul(&masks.get(step)?)?;
                h = cell(&gi.get(step)?, &h, layer, h3)?;
                outputs.push(h.clone());
            }
            finals.push(h);
            input = Tensor::stack(&outputs, 0)?;
        }
        Ok((input, Tensor::stack(&finals, 0)?))
    }

    /// One step: `x` [N,input], `hidden` [layers,N,hidden], `masks` [N] → ([N,hidden], hidden').
    pub fn forward_step(
        &self,
        x: &Tensor,
        hidden: &Tensor,
        masks: &Tensor,
    ) -> Result<(Tensor, Tensor)> {
        let (out, h) = self.forward_sequence(&x.unsqueeze(0)?, hidden, &masks.unsqueeze(0)?)?;
        Ok((out.squeeze(0)?, h))
    }
}

/// r = σ(Wx_r + Wh_r), z = σ(Wx_z + Wh_z), n = tanh(Wx_n + r ⊙ Wh_n), h' = (1 − z) ⊙ n + z ⊙ h.
fn cell(gi: &Tensor, h: &Tensor, layer: &GruLayer, hs: usize) -> Result<Tensor> {
    let gh = h.matmul(&layer.w_hh_t)?.broadcast_add(&layer.b_hh)?;
    let r = sigmoid(&(gi.narrow(D::Minus1, 0, hs)? + gh.narrow(D::Minus1, 0, hs)?)?)?;
    let z = sigmoid(&(gi.narrow(D::Minus1, hs, hs)? + gh.narrow(D::Minus1, hs, hs)?)?)?;
    let n =
        (gi.narrow(D::Minus1, 2 * hs, hs)? + (r * gh.narrow(D::Minus1, 2 * hs, hs)?)?)?.tanh()?;
    // h' = n + z ⊙ (h − n)
    &n + (z * (h - &n)?)?
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use std::collections::HashMap;

    /// A 1-input, 1-hidden, 1-layer GRU with hand-picked weights.
    fn tiny() -> Gru {
        let dev = Device::Cpu;
        let mut ts = HashMap::new();
        // rows: r, z, n
        ts.insert(
            "weight_ih_l0".to_string(),
            Tensor::new(&[[0.5f32], [-1.0], [2.0]], &dev).unwrap(),
        );
        ts.insert(
            "weight_hh_l0".to_string(),
            Tensor::new(&[[1.0f32], [0.5], [-1.0]], &dev).unwrap(),
        );
        ts.insert(
            "bias_ih_l0".to_string(),
            Tensor::new(&[0.1f32, 0.0, -0.2], &dev).unwrap(),
        );
        ts.insert(
            "bias_hh_l0".to_string(),
            Tensor::new(&[0.0f32, 0.2, 0.3], &dev).unwrap(),
        );
        Gru::new(1, 1, 1, VarBuilder::from_tensors(ts, DType::F32, &dev)).unwrap()
    }

    fn sig(v: f64) -> f64 {
        1.0 / (1.0 + (-v).exp())
    }

    #[test]
    fn step_matches_hand_computation() -> Result<()> {
        let dev = Device::Cpu;
        let gru = tiny();
        let (x, h) = (0.8f64, 0.4f64);
        // w_ih = (0.5, -1, 2), w_hh = (1, 0.5, -1), b_ih = (0.1, 0, -0.2), b_hh = (0, 0.2, 0.3)
        let r = sig(0.5 * x + 0.1 + h);
        let z = sig(-x + 0.5 * h + 0.2);
        let n = (2.0 * x - 0.2 + r * (0.3 - h)).tanh();
        let expected = (1.0 - z) * n + z * h;
        let xt = Tensor::new(&[[x as f32]], &dev)?;
        let ht = Tensor::new(&[[[h as f32]]], &dev)?;
        let (out, h2) = gru.forward_step(&xt, &ht, &Tensor::new(&[1f32], &dev)?)?;
        let got = out.flatten_all()?.to_vec1::<f32>()?[0] as f64;
        assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
        assert_eq!(h2.flatten_all()?.to_vec1::<f32>()?[0] as f64, got);
        Ok(())
    }

    #[test]
    fn a_zero_mask_resets_the_hidden_state() -> Result<()> {
        let dev = Device::Cpu;
        let gru = tiny();
        let x = Tensor::new(&[[0.3f32]], &dev)?;
        let from_zero = gru
            .forward_step(
                &x,
                &Tensor::zeros((1, 1, 1), DType::F32, &dev)?,
                &Tensor::new(&[1f32], &dev)?,
            )?
            .0;
        let warm = Tensor::new(&[[[0.9f32]]], &dev)?;
        let masked = gru.forward_step(&x, &warm, &Tensor::new(&[0f32], &dev)?)?.0;
        let unmasked = gru.forward_step(&x, &warm, &Tensor::new(&[1f32], &dev)?)?.0;
        let v = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap()[0];
        assert_eq!(v(&masked), v(&from_zero));
        assert!((v(&unmasked) - v(&from_zero)).abs() > 1e-3);
        Ok(())
    }

    #[test]
    fn sequence_equals_repeated_steps_with_masks() -> Result<()> {
        let dev = Device::Cpu;
        let vm = candle_nn::VarMap::new();
        let gru = Gru::new(5, 4, 2, crate::nn::init::seeded_var_builder(&vm, 9, &dev))?;
        let x = Tensor::rand(-1f32, 1., (6, 3, 5), &dev)?;
        let masks = Tensor::new(
            &[
                [0f32, 0., 0.],
                [1., 1., 1.],
                [1., 0., 1.],
                [1., 1., 1.],
                [0., 1., 1.],
                [1., 1., 0.],
            ],
            &dev,
        )?;
        let h0 = Tensor::rand(-1f32, 1., (2, 3, 4), &dev)?;
        let (seq, h_seq) = gru.forward_sequence(&x, &h0, &masks)?;
        let mut h = h0;
        for t in 0..6 {
            let (out, h2) = gru.forward_step(&x.get(t)?, &h, &masks.get(t)?)?;
            let diff = (out - seq.get(t)?)?
                .abs()?
                .flatten_all()?
                .max(0)?
                .to_scalar::<f32>()?;
            assert!(diff < 1e-6, "step {t}: {diff}");
            h = h2;
        }
        let diff = (h - h_seq)?
            .abs()?
            .flatten_all()?
            .max(0)?
            .to_scalar::<f32>()?;
        assert!(diff < 1e-6);
        let err = gru
            .forward_sequence(&x, &Tensor::zeros((1, 3, 4), DType::F32, &dev)?, &masks)
            .unwrap_err();
        assert!(err.to_string().contains("[2, 3, 4]"), "{err}");
        Ok(())
    }
}
