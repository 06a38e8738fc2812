//! Audio goals as pictures: a downsampled waveform and a log-power spectrogram (short-time
//! Fourier transform, 25 ms Hann windows every 10 ms).

/// A log-power spectrogram, `frames` columns of `bins` frequencies (0 Hz to Nyquist).
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrogram {
    /// Time frames (10 ms apart).
    pub frames: usize,
    /// Frequency bins per frame.
    pub bins: usize,
    /// Power in dB, frame-major: `db[frame * bins + bin]`.
    pub db: Vec<f32>,
}

impl Spectrogram {
    /// Grey image bytes, `bins` rows (highest frequency on top) × `frames` columns, the top
    /// 80 dB mapped to 0..255.
    pub fn to_l8_image(&self) -> Vec<u8> {
        let max = self.db.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let floor = max - 80.0;
        let mut out = vec![0u8; self.frames * self.bins];
        for f in 0..self.frames {
            for b in 0..self.bins {
                let v = ((self.db[f * self.bins + b] - floor) / 80.0).clamp(0.0, 1.0);
                out[(self.bins - 1 - b) * self.frames + f] = (v * 255.0).round() as u8;
            }
        }
        out
    }
}

/// Mixes interleaved `channels` down to mono; a sample count not divisible by the channel
/// count, or zero channels, is an error.
pub(super) fn mono(samples: &[f32], channels: u16) -> Result<Vec<f32>, String> {
    let c = channels as usize;
    if c == 0 || !samples.len().is_multiple_of(c) {
        return Err(format!(
            "{} samples do not split into {channels} channels",
            samples.len()
        ));
    }
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(format!("sample {i} is {} (not finite)", samples[i]));
    }
    Ok(samples
        .chunks(c)
        .map(|frame| frame.iter().sum::<f32>() / c as f32)
        .collect())
}

/// At most `points` waveform points: x = time in ms, y = −amplitude × 100 (image axes point
/// down), each point the extreme sample of its bucket so peaks stay visible.
pub(super) fn waveform(mono: &[f32], sample_rate: u32, points: usize) -> Vec<[f32; 2]> {
    let bucket = mono.len().div_ceil(points.max(1)).max(1);
    mono.chunks(bucket)
        .enumerate()
        .map(|(i, chunk)| {
            let peak = chunk
                .iter()
                .copied()
                .fold(0.0f32, |a, s| if s.abs() > a.abs() { s } else { a });
            let t_ms = (i * bucket) as f32 * 1000.0 / sample_rate as f32;
            [t_ms, -peak * 100.0]
        })
        .collect()
}

/// The log-power spectrogram of a mono clip (25 ms Hann windows, 10 ms hop; a clip shorter
/// than one window is zero-padded to one frame).
pub fn spectrogram(mono: &[f32], sample_rate: u32) -> Spectrogram {
    let window = ((sample_rate as f32 * 0.025).round() as usize).max(8);
    let hop = ((sample_rate as f32 * 0.010).round() as usize).max(1);
    let bins = window / 2 + 1;
    let frames = if mono.len() <= window {
        1
    } else {
        1 + (mono.len() - window) / hop
    };
    let hann: Vec<f32> = (0..window)
        .map(|n| 0.5 - 0.5 * (2.0 * std::f32::consts::PI * n as f32 / window as f32).cos())
        .collect();
    // Twiddles cos/sin(2π k n / N) for k < bins, n < N, via the (k n mod N) table.
    let table: Vec<(f32, f32)> = (0..window)
        .map(|m| {
            let a = 2.0 * std::f32::consts::PI * m as f32 / window as f32;
            (a.cos(), a.sin())
        })
        .collect();
    let mut db = vec![0.0f32; frames * bins];
    let mut frame = vec![0.0f32; window];
    for f in 0..frames {
        let start = f * hop;
        for n in 0..window {
            frame[n] = mono.get(start + n).copied().unwrap_or(0.0) * hann[n];
        }
        for k in 0..bins {
            let (mut re, mut im) = (0.0f32, 0.0f32);
            for (n, x) in frame.iter().enumerate() {
                let (c, s) = table[(k * n) % window];
                re += x * c;
                im -= x * s;
            }
            db[f * bins + k] = 10.0 * (re * re + im * im + 1e-10).log10();
        }
    }
    Spectrogram { frames, bins, db }
}
