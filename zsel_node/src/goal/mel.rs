//! Log-mel spectrograms computed in Rust (Hann window, radix-2 FFT, triangular HTK mel filters),
//! rendered as a square 8-bit-range image so the audio goal encoder can be a ResNet9.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

/// Lowest and highest accepted sample rates (Hz); anything else is a corrupt header.
pub const SAMPLE_RATE_RANGE: (u32, u32) = (4_000, 192_000);
/// Longest accepted clip in seconds.
pub const MAX_SECONDS: f32 = 60.0;

/// How audio becomes a spectrogram image; saved in the model manifest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MelConfig {
    /// Analysis window length in milliseconds (FFT size is the next power of two).
    pub window_ms: f32,
    /// Hop between windows in milliseconds.
    pub hop_ms: f32,
    /// Lowest filter edge in Hz.
    pub f_min: f32,
    /// Highest filter edge in Hz (capped at Nyquist).
    pub f_max: f32,
    /// Dynamic range in dB mapped to 0..255 (below max − range is 0).
    pub db_range: f32,
}

impl Default for MelConfig {
    fn default() -> Self {
        MelConfig {
            window_ms: 25.0,
            hop_ms: 10.0,
            f_min: 20.0,
            f_max: 8_000.0,
            db_range: 80.0,
        }
    }
}

/// Checks a clip: finite samples, a plausible rate, at least one window, at most `MAX_SECONDS`.
pub fn validate_clip(samples: &[f32], sample_rate: u32, config: &MelConfig) -> Result<()> {
    let (lo, hi) = SAMPLE_RATE_RANGE;
    if !(lo..=hi).contains(&sample_rate) {
        bail!("audio sample rate {sample_rate} Hz is outside {lo}..={hi} Hz")
    }
    if samples.is_empty() {
        bail!("audio clip is empty")
    }
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        bail!("audio sample {i} is {} (must be finite)", samples[i])
    }
    let window = window_len(sample_rate, config);
    if samples.len() < window {
        bail!(
            "audio clip has {} samples, shorter than one {} ms window ({window} samples)",
            samples.len(),
            config.window_ms
        )
    }
    let seconds = samples.len() as f32 / sample_rate as f32;
    if seconds > MAX_SECONDS {
        bail!("audio clip lasts {seconds:.1} s, longer than {MAX_SECONDS} s")
    }
    Ok(())
}

fn window_len(sample_rate: u32, config: &MelConfig) -> usize {
    ((config.window_ms / 1000.0 * sample_rate as f32).round() as usize).max(2)
}

fn hz_to_mel(f: f32) -> f32 {
    2595.0 * (1.0 + f / 700.0).log10()
}

fn mel_to_hz(m: f32) -> f32 {
    700.0 * (10f32.powf(m / 2595.0) - 1.0)
}

/// In-place iterative radix-2 FFT of (re, im) with precomputed twiddles `tw` (`twiddles(n)`);
/// the length must be a power of two.
fn fft(re: &mut [f32], im: &mut [f32], tw: &[(f32, f32)]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let step = n / len;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (c, s) = tw[k * step];
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * c - im[b] * s;
                let ti = re[b] * s + im[b] * c;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len <<= 1;
    }
}

/// (cos, sin) of −2πk/n for k < n/2.
fn twiddles(n: usize) -> Vec<(f32, f32)> {
    (0..n / 2)
        .map(|k| {
            let (s, c) = (-std::f64::consts::TAU * k as f64 / n as f64).sin_cos();
            (c as f32, s as f32)
        })
        .collect()
}

/// Power mel spectrogram: `n_mels` rows (low to high frequency) × frames.
pub fn mel_power(
    samples: &[f32],
    sample_rate: u32,
    n_mels: usize,
    config: &MelConfig,
) -> Result<Vec<Vec<f32>>> {
    validate_clip(samples, sample_rate, config)?;
    if n_mels == 0 {
        bail!("n_mels must be positive")
    }
    let win = window_len(sample_rate, config);
    let hop = ((config.hop_ms / 1000.0 * sample_rate as f32).round() as usize).max(1);
    let n_fft = win.next_power_of_two();
    let bins = n_fft / 2 + 1;
    let hann: Vec<f32> = (0..win)
        .map(|i| 0.5 - 0.5 * (std::f32::consts::TAU * i as f32 / win as f32).cos())
        .collect();
    let nyquist = sample_rate as f32 / 2.0;
    let (m_lo, m_hi) = (
        hz_to_mel(config.f_min.max(0.0)),
        hz_to_mel(config.f_max.min(nyquist)),
    );
    if m_hi <= m_lo {
        bail!(
            "mel range {}..{} Hz is empty at {sample_rate} Hz",
            config.f_min,
            config.f_max
        )
    }
    let edges: Vec<f32> = (0..n_mels + 2)
        .map(|i| {
            mel_to_hz(m_lo + (m_hi - m_lo) * i as f32 / (n_mels + 1) as f32) / sample_rate as f32
                * n_fft as f32
        })
        .collect();
    let frames = 1 + (samples.len() - win) / hop;
    let mut out = vec![vec![0f32; frames]; n_mels];
    let (mut re, mut im) = (vec![0f32; n_fft], vec![0f32; n_fft]);
    let mut power = vec![0f32; bins];
    let tw = twiddles(n_fft);
    for f in 0..frames {
        re.iter_mut().for_each(|v| *v = 0.0);
        im.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..win {
            re[i] = samples[f * hop + i] * hann[i];
        }
        fft(&mut re, &mut im, &tw);
        for b in 0..bins {
            power[b] = re[b] * re[b] + im[b] * im[b];
        }
        for (m, row) in out.iter_mut().enumerate() {
            let (l, c, r) = (edges[m], edges[m + 1], edges[m + 2]);
            let mut acc = 0.0;
            let first = l.floor().max(0.0) as usize;
            let last = (r.ceil() as usize).min(bins - 1);
            for (b, p) in power.iter().enumerate().take(last + 1).skip(first) {
                let x = b as f32;
                let w = if x <= c {
                    (x - l) / (c - l).max(1e-6)
                } else {
                    (r - x) / (r - c).max(1e-6)
                };
                if w > 0.0 {
                    acc += w * p;
                }
            }
            row[f] = acc;
        }
    }
    Ok(out)
}

/// The spectrogram as a `size`×`size` image (row 0 = highest band), values 0..255: dB relative to
/// the clip's peak over `db_range`, time resampled linearly to `size` columns.
pub fn spectrogram_image(
    samples: &[f32],
    sample_rate: u32,
    size: usize,
    config: &MelConfig,
) -> Result<Vec<f32>> {
    let mel = mel_power(samples, sample_rate, size, config)?;
    let db: Vec<Vec<f32>> = mel
        .iter()
        .map(|row| row.iter().map(|p| 10.0 * p.max(1e-10).log10()).collect())
        .collect();
    let peak = db
        .iter()
        .flatten()
        .fold(f32::NEG_INFINITY, |a, &b| a.max(b));
    let frames = db[0].len();
    let mut img = vec![0f32; size * size];
    for (m, row) in db.iter().enumerate() {
        let y = size - 1 - m;
        for x in 0..size {
            let t = if size > 1 {
                x as f32 * (frames - 1) as f32 / (size - 1) as f32
            } else {
                0.0
            };
            let (i, frac) = (t.floor() as usize, t - t.floor());
            let v = if i + 1 < frames {
                row[i] * (1.0 - frac) + row[i + 1] * frac
            } else {
                row[i]
            };
            img[y * size + x] =
                ((v - (peak - config.db_range)) / config.db_range).clamp(0.0, 1.0) * 255.0;
        }
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(freq: f32, sr: u32, seconds: f32) -> Vec<f32> {
        (0..(sr as f32 * seconds) as usize)
            .map(|i| (std::f32::consts::TAU * freq * i as f32 / sr as f32).sin())
            .collect()
    }

    #[test]
    fn fft_of_an_impulse_is_flat_and_of_a_cosine_is_two_peaks() {
        let (mut re, mut im) = (vec![0f32; 8], vec![0f32; 8]);
        re[0] = 1.0;
        fft(&mut re, &mut im, &twiddles(8));
        assert!(re.iter().all(|v| (v - 1.0).abs() < 1e-6) && im.iter().all(|v| v.abs() < 1e-6));
        let mut re: Vec<f32> = (0..16)
            .map(|i| (std::f32::consts::TAU * 3.0 * i as f32 / 16.0).cos())
            .collect();
        let mut im = vec![0f32; 16];
        fft(&mut re, &mut im, &twiddles(16));
        assert!((re[3] - 8.0).abs() < 1e-4 && (re[13] - 8.0).abs() < 1e-4 && re[5].abs() < 1e-4);
    }

    #[test]
    fn a_higher_tone_lights_a_higher_band_at_any_sample_rate() -> Result<()> {
        let c = MelConfig::default();
        for sr in [16_000u32, 44_100] {
            let band = |f: f32| -> Result<usize> {
                let mel = mel_power(&tone(f, sr, 0.5), sr, 64, &c)?;
                let energy: Vec<f32> = mel.iter().map(|r| r.iter().sum()).collect();
                Ok((0..64)
                    .max_by(|&a, &b| energy[a].total_cmp(&energy[b]))
                    .unwrap())
            };
            let (low, high) = (band(300.0)?, band(3000.0)?);
            assert!(high > low + 10, "sr {sr}: bands {low} {high}");
        }
        let img = spectrogram_image(&tone(1000.0, 16_000, 1.0), 16_000, 32, &c)?;
        assert_eq!(img.len(), 32 * 32);
        assert!(img.iter().all(|v| (0.0..=255.0).contains(v)) && img.iter().any(|v| *v > 250.0));
        Ok(())
    }

    #[test]
    fn bad_clips_are_errors() {
        let c = MelConfig::default();
        let e = |s: &[f32], sr| validate_clip(s, sr, &c).unwrap_err().to_string();
        assert!(e(&[], 16_000).contains("empty"));
        assert!(e(&[0.0, f32::NAN, 0.0], 16_000).contains("NaN"));
        assert!(e(&[f32::INFINITY; 1000], 16_000).contains("inf"));
        assert!(e(&[0.0; 1000], 7).contains("7 Hz"));
        assert!(e(&[0.0; 1000], 10_000_000).contains("10000000"));
        assert!(e(&[0.0; 10], 16_000).contains("10 samples"));
        assert!(e(&vec![0.0; 16_000 * 61], 16_000).contains("61.0 s"));
    }
}
