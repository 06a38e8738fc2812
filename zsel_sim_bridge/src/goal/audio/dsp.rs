//! Small signal-processing pieces the audio synthesizers and tests share: RBJ biquad filters,
//! Gaussian noise and envelopes.

use rand::Rng;
use std::f32::consts::PI;

/// A second-order IIR filter (Robert Bristow-Johnson's audio EQ cookbook), direct form I.
#[derive(Clone, Copy, Debug)]
pub struct Biquad {
    b: [f32; 3],
    a: [f32; 2],
    x: [f32; 2],
    y: [f32; 2],
}

impl Biquad {
    fn from_coeffs(b0: f32, b1: f32, b2: f32, a0: f32, a1: f32, a2: f32) -> Biquad {
        Biquad {
            b: [b0 / a0, b1 / a0, b2 / a0],
            a: [a1 / a0, a2 / a0],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    fn omega(freq: f32, rate: f32) -> (f32, f32) {
        let w = 2.0 * PI * (freq / rate).clamp(1e-5, 0.49);
        (w.cos(), w.sin())
    }

    /// Band-pass with unit peak gain at `freq`, bandwidth set by `q`.
    pub fn bandpass(freq: f32, q: f32, rate: f32) -> Biquad {
        let (c, s) = Biquad::omega(freq, rate);
        let alpha = s / (2.0 * q);
        Biquad::from_coeffs(alpha, 0.0, -alpha, 1.0 + alpha, -2.0 * c, 1.0 - alpha)
    }

    /// Low-pass at `freq` (Butterworth at q = 0.707).
    pub fn lowpass(freq: f32, q: f32, rate: f32) -> Biquad {
        let (c, s) = Biquad::omega(freq, rate);
        let alpha = s / (2.0 * q);
        Biquad::from_coeffs(
            (1.0 - c) / 2.0,
            1.0 - c,
            (1.0 - c) / 2.0,
            1.0 + alpha,
            -2.0 * c,
            1.0 - alpha,
        )
    }

    /// High-pass at `freq` (Butterworth at q = 0.707).
    pub fn highpass(freq: f32, q: f32, rate: f32) -> Biquad {
        let (c, s) = Biquad::omega(freq, rate);
        let alpha = s / (2.0 * q);
        Biquad::from_coeffs(
            (1.0 + c) / 2.0,
            -(1.0 + c),
            (1.0 + c) / 2.0,
            1.0 + alpha,
            -2.0 * c,
            1.0 - alpha,
        )
    }

    /// Takes over another filter's delay line, so a filter can be retuned without a click.
    pub fn copy_state(&mut self, other: &Biquad) {
        self.x = other.x;
        self.y = other.y;
    }

    /// Filters one sample.
    pub fn process(&mut self, x: f32) -> f32 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

/// A standard-normal sample (Box–Muller), so no distribution crate is needed.
pub fn gaussian(rng: &mut impl Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// A raised-cosine (Hann) window value for phase `t` in [0, 1].
pub fn hann(t: f32) -> f32 {
    if !(0.0..=1.0).contains(&t) {
        0.0
    } else {
        0.5 - 0.5 * (2.0 * PI * t).cos()
    }
}

/// Attack-decay envelope: linear rise over `attack` s, then exponential decay with time constant `tau` s.
pub fn attack_decay(t: f32, attack: f32, tau: f32) -> f32 {
    if t < 0.0 {
        0.0
    } else if t < attack {
        t / attack
    } else {
        (-(t - attack) / tau).exp()
    }
}

/// Scales a signal so its largest magnitude is `peak` (silence stays silent).
pub fn normalize_peak(samples: &mut [f32], peak: f32) {
    let max = samples.iter().fold(0f32, |m, s| m.max(s.abs()));
    if max > 0.0 {
        let k = peak / max;
        samples.iter_mut().for_each(|s| *s *= k);
    }
}

/// Root-mean-square level.
pub fn rms(samples: &[f32]) -> f32 {
    if samples.is_empty() {
        return 0.0;
    }
    (samples.iter().map(|s| s * s).sum::<f32>() / samples.len() as f32).sqrt()
}
