//! Helpers shared by the kernels' integration tests.

use candle_core::{Device, Result, Tensor, Var};

/// Small deterministic RNG (xorshift64*), so failures reproduce.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    pub fn pick<T: Copy>(&mut self, v: &[T]) -> T {
        v[self.below(v.len())]
    }
    /// A tensor of N(0, std²) values.
    pub fn normal(&mut self, shape: &[usize], std: f64) -> Tensor {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = (0..n)
            .map(|_| {
                let (a, b) = (
                    (self.next() >> 11) as f64 / (1u64 << 53) as f64,
                    (self.next() >> 11) as f64 / (1u64 << 53) as f64,
                );
                (std * (-2.0 * (a + 1e-12).ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos())
                    as f32
            })
            .collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }
}

/// Stock convolution in a form whose candle backward works for every shape: candle's conv2d
/// backward fails unless (h + 2p − k) is a multiple of the stride, so pad explicitly and crop the
/// rows/columns no output reads (both differentiable) before a padding-free stock conv.
#[allow(dead_code)]
pub fn stock_conv(x: &Tensor, w: &Tensor, stride: usize, pad: usize) -> Result<Tensor> {
    let (_, _, h, wd) = x.dims4()?;
    let k = w.dim(2)?;
    let x = x.pad_with_zeros(2, pad, pad)?.pad_with_zeros(3, pad, pad)?;
    let (ho, wo) = (
        (h + 2 * pad - k) / stride + 1,
        (wd + 2 * pad - k) / stride + 1,
    );
    let x = x
        .narrow(2, 0, (ho - 1) * stride + k)?
        .narrow(3, 0, (wo - 1) * stride + k)?;
    x.conv2d(w, 0, stride, 1, 1)
}

/// max |a − b| over all elements.
#[allow(dead_code)]
pub fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    max_abs(&(a - b).unwrap())
}

/// max |t| over all elements.
fn max_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// max |ours − stock| / max |stock|, the error measure of every kernel test.
#[allow(dead_code)]
pub fn rel_err(ours: &Tensor, stock: &Tensor) -> f32 {
    assert_eq!(ours.dims(), stock.dims(), "shapes differ");
    max_abs_diff(ours, stock) / max_abs(stock).max(1e-12)
}

/// Fails `what` when [`rel_err`] exceeds 1e-4.
#[allow(dead_code)]
pub fn assert_close(what: &str, ours: &Tensor, stock: &Tensor) {
    let e = rel_err(ours, stock);
    assert!(e <= 1e-4, "{what}: relative error {e:e} > 1e-4");
}

/// Runs `f` on stock and zsel paths with the same inputs; compares outputs and the gradients of
/// `Σ out · r` with respect to every input.
#[allow(dead_code)]
pub fn check(
    what: &str,
    inputs: &[Tensor],
    rng: &mut Rng,
    f: impl Fn(bool, &[Tensor]) -> Result<Tensor>,
) {
    let run = |zsel: bool| {
        let vars: Vec<Var> = inputs
            .iter()
            .map(|t| Var::from_tensor(t).unwrap())
            .collect();
        let ts: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
        let out = f(zsel, &ts).unwrap();
        (vars, out)
    };
    let (sv, so) = run(false);
    let (zv, zo) = run(true);
    assert_close(&format!("{what} forward"), &zo, &so);
    let r = rng.normal(so.dims(), 1.0);
    let sg = (&so * &r)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap_or_else(|e| panic!("{what}: stock backward: {e}"));
    let zg = (&zo * &r).unwrap().sum_all().unwrap().backward().unwrap();
    for (i, (s, z)) in sv.iter().zip(&zv).enumerate() {
        let (gs, gz) = (
            sg.get(s).expect("stock grad"),
            zg.get(z).expect("zsel grad"),
        );
        assert_close(&format!("{what} grad of input {i}"), gz, gs);
    }
}
