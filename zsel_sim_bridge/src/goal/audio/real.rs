//! The real toilet-flush recording (Ogg Vorbis, 44.1 kHz, CC BY-SA 4.0), decoded, mixed to mono
//! and resampled to 16 kHz: a held-out test of synthetic-to-real audio transfer, never trained on.

use super::{cut_clip, dsp, AudioClip, SAMPLE_RATE, SOURCE_PEAK};
use anyhow::{bail, Context, Result};
use lewton::inside_ogg::OggStreamReader;
use std::f32::consts::PI;
use std::path::{Path, PathBuf};

/// Path of the real toilet recording inside the data folder (see `data_dir`).
pub const REAL_TOILET_CLIP: &str = "audio/toilet/homedecor_toilet_flush.ogg";

/// Decodes an Ogg Vorbis file into mono f32 samples at its own rate (channels averaged).
pub fn decode_ogg_mono(path: &Path) -> Result<AudioClip> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("opening audio file {}", path.display()))?;
    let mut reader = OggStreamReader::new(std::io::BufReader::new(file))
        .with_context(|| format!("audio file {}: not an Ogg Vorbis stream", path.display()))?;
    let channels = reader.ident_hdr.audio_channels as usize;
    let rate = reader.ident_hdr.audio_sample_rate;
    if channels == 0 || rate == 0 {
        bail!(
            "audio file {}: header has {channels} channels at {rate} Hz",
            path.display()
        );
    }
    let mut samples = Vec::new();
    while let Some(packet) = reader
        .read_dec_packet_itl()
        .with_context(|| format!("audio file {}: corrupt Vorbis packet", path.display()))?
    {
        for frame in packet.chunks(channels) {
            samples.push(frame.iter().map(|&s| s as f32 / 32768.0).sum::<f32>() / channels as f32);
        }
    }
    if samples.is_empty() {
        bail!("audio file {}: no samples", path.display());
    }
    Ok(AudioClip {
        sample_rate: rate,
        samples,
    })
}

/// Resamples with a Hann-windowed sinc low-pass (32 taps a side) at the lower Nyquist rate.
pub fn resample(clip: &AudioClip, rate: u32) -> AudioClip {
    if clip.sample_rate == rate {
        return clip.clone();
    }
    let ratio = rate as f64 / clip.sample_rate as f64;
    let cutoff = ratio.min(1.0) as f32 * 0.95;
    let n_out = (clip.samples.len() as f64 * ratio).floor() as usize;
    let half = 32i64;
    let x = &clip.samples;
    let samples = (0..n_out)
        .map(|i| {
            let centre = i as f64 / ratio;
            let c = centre.floor() as i64;
            let mut acc = 0f32;
            let mut norm = 0f32;
            for k in (c - half + 1)..=(c + half) {
                if k < 0 || k as usize >= x.len() {
                    continue;
                }
                let t = (k as f64 - centre) as f32;
                let arg = PI * cutoff * t;
                let sinc = if arg.abs() < 1e-6 {
                    1.0
                } else {
                    arg.sin() / arg
                };
                let w = 0.5 + 0.5 * (PI * t / half as f32).cos();
                let h = sinc * w;
                acc += x[k as usize] * h;
                norm += h;
            }
            if norm.abs() > 1e-6 {
                acc / norm
            } else {
                0.0
            }
        })
        .collect();
    AudioClip {
        sample_rate: rate,
        samples,
    }
}

/// The real toilet flush as an audio goal: mono, 16 kHz, peak-normalized like the synthetic
/// sources, padded with silence to 4 s, scaled for `distance` metres.
pub fn real_toilet_clip(distance: f32) -> Result<AudioClip> {
    let path: PathBuf = crate::data_dir::data_dir().join(REAL_TOILET_CLIP);
    let mut clip = resample(&decode_ogg_mono(&path)?, SAMPLE_RATE);
    dsp::normalize_peak(&mut clip.samples, SOURCE_PEAK);
    Ok(cut_clip(&clip, 0, super::loudness_gain(distance)))
}

#[cfg(test)]
mod tests {
    use super::super::{dsp::rms, CLIP_SAMPLES};
    use super::*;

    #[test]
    fn real_clip_decodes_to_a_4s_16khz_goal() {
        let raw = decode_ogg_mono(&crate::data_dir::data_dir().join(REAL_TOILET_CLIP)).unwrap();
        assert_eq!(raw.sample_rate, 44_100);
        assert!((raw.seconds() - 3.77).abs() < 0.05, "{} s", raw.seconds());
        let goal = real_toilet_clip(1.0).unwrap();
        assert_eq!(goal.sample_rate, SAMPLE_RATE);
        assert_eq!(goal.samples.len(), CLIP_SAMPLES);
        assert!(goal.samples.iter().all(|s| s.abs() <= 1.0));
        let peak = goal.samples.iter().fold(0f32, |m, s| m.max(s.abs()));
        assert!((peak - SOURCE_PEAK).abs() < 1e-3 && rms(&goal.samples) > 0.02);
        // The tail beyond the recording is silence.
        assert!(goal.samples[CLIP_SAMPLES - 100..].iter().all(|&s| s == 0.0));
    }

    #[test]
    fn resample_keeps_a_tone() {
        let tone = AudioClip {
            sample_rate: 44_100,
            samples: (0..44_100)
                .map(|i| (2.0 * PI * 440.0 * i as f32 / 44_100.0).sin())
                .collect(),
        };
        let out = resample(&tone, 16_000);
        assert_eq!(out.samples.len(), 16_000);
        for (i, s) in out.samples.iter().enumerate().skip(100).take(15_800) {
            let want = (2.0 * PI * 440.0 * i as f32 / 16_000.0).sin();
            assert!((s - want).abs() < 0.02, "sample {i}: {s} vs {want}");
        }
    }

    #[test]
    fn bad_audio_file_is_an_error_naming_it() {
        let p = std::env::temp_dir().join(format!("zsel_bad_{}.ogg", std::process::id()));
        std::fs::write(&p, b"not an ogg file at all").unwrap();
        let msg = format!("{:#}", decode_ogg_mono(&p).unwrap_err());
        assert!(msg.contains("zsel_bad_") && msg.contains("Ogg"), "{msg}");
        std::fs::remove_file(&p).unwrap();
    }
}
