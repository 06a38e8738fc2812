//! Audio goals: a 4 s mono 16 kHz clip of the goal category, cut at a random offset from longer
//! synthesized source clips (train and test sources disjoint) and scaled by the distance to the
//! goal. The one real recording (a toilet flush) is kept as a held-out synthetic-to-real test.

pub mod dsp;
mod real;
pub mod synth;

pub use real::{decode_ogg_mono, real_toilet_clip, resample, REAL_TOILET_CLIP};

use super::GoalSplit;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;
use std::sync::{Arc, OnceLock};
use zsel_msgs::vocab::ObjectCategory;

/// Sample rate (Hz) of every audio goal.
pub const SAMPLE_RATE: u32 = 16_000;
/// Length (s) of an audio goal.
pub const CLIP_SECONDS: f32 = 4.0;
/// Samples in an audio goal.
pub const CLIP_SAMPLES: usize = (SAMPLE_RATE as f32 * CLIP_SECONDS) as usize;
/// Length (s) of a synthesized source clip from which goals are cut.
pub const SOURCE_SECONDS: f32 = 12.0;
/// Source clips per category: indices `0..8` train, `8..10` test.
pub const SOURCES_PER_CATEGORY: u32 = 10;
/// Source clips per category in the train split.
pub const TRAIN_SOURCES: u32 = 8;
/// Peak level of a source clip before distance scaling.
pub const SOURCE_PEAK: f32 = 0.9;

/// A mono clip of f32 samples in [-1, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct AudioClip {
    /// Samples per second.
    pub sample_rate: u32,
    /// The samples, in [-1, 1].
    pub samples: Vec<f32>,
}

impl AudioClip {
    /// Length in seconds.
    pub fn seconds(&self) -> f32 {
        self.samples.len() as f32 / self.sample_rate as f32
    }
}

/// The source-clip indices of a split (disjoint between train and test).
pub fn source_indices(split: GoalSplit) -> Range<u32> {
    match split {
        GoalSplit::Train => 0..TRAIN_SOURCES,
        GoalSplit::Test => TRAIN_SOURCES..SOURCES_PER_CATEGORY,
    }
}

/// Loudness gain at `distance` metres from the sounding object: inverse-distance law, 1 within 1 m.
pub fn loudness_gain(distance: f32) -> f32 {
    1.0 / distance.max(1.0)
}

/// One synthesized source clip, the same for the same (category, index) on every machine.
pub fn source_clip(category: ObjectCategory, index: u32) -> Arc<AudioClip> {
    static CACHE: OnceLock<Vec<OnceLock<Arc<AudioClip>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| {
        (0..6 * SOURCES_PER_CATEGORY)
            .map(|_| OnceLock::new())
            .collect()
    });
    let make = || {
        let seed = super::stable_hash(format!("audio/{}/{index}", category.name()).as_bytes());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = (SOURCE_SECONDS * SAMPLE_RATE as f32) as usize;
        let mut samples = synth::synthesize(category, n, SAMPLE_RATE as f32, &mut rng);
        dsp::normalize_peak(&mut samples, SOURCE_PEAK);
        Arc::new(AudioClip {
            sample_rate: SAMPLE_RATE,
            samples,
        })
    };
    if index < SOURCES_PER_CATEGORY {
        cache[category.index() * SOURCES_PER_CATEGORY as usize + index as usize]
            .get_or_init(make)
            .clone()
    } else {
        make()
    }
}

/// Cuts a [`CLIP_SECONDS`] window starting at `offset` samples and scales it by `gain`; a source
/// shorter than a clip is padded with silence.
pub fn cut_clip(source: &AudioClip, offset: usize, gain: f32) -> AudioClip {
    let mut samples = vec![0f32; CLIP_SAMPLES];
    let start = offset.min(source.samples.len());
    for (d, s) in samples.iter_mut().zip(&source.samples[start..]) {
        *d = (s * gain).clamp(-1.0, 1.0);
    }
    AudioClip {
        sample_rate: source.sample_rate,
        samples,
    }
}

/// An audio goal: a random source clip of `category` from `split`, cut at a random offset and
/// scaled by [`loudness_gain`] of `distance` (metres from the agent to the goal).
pub fn audio_goal(
    category: ObjectCategory,
    split: GoalSplit,
    distance: f32,
    rng: &mut impl Rng,
) -> AudioClip {
    let index = rng.random_range(source_indices(split));
    let source = source_clip(category, index);
    let max_offset = source.samples.len().saturating_sub(CLIP_SAMPLES);
    let offset = rng.random_range(0..=max_offset);
    cut_clip(&source, offset, loudness_gain(distance))
}

#[cfg(test)]
mod tests {
    use super::dsp::{rms, Biquad};
    use super::*;

    /// A crude timbre print: log energies in 16 log-spaced bands, how bursty three broad bands
    /// are over 25 ms frames, and the share of near-silent frames.
    fn features(clip: &AudioClip) -> Vec<f32> {
        let rate = clip.sample_rate as f32;
        let total = rms(&clip.samples).max(1e-6);
        let mut f = Vec::new();
        let mut frames_by_band = Vec::new();
        for k in 0..16 {
            let centre = 80.0 * (7000.0f32 / 80.0).powf(k as f32 / 15.0);
            let mut bp = Biquad::bandpass(centre, 2.0, rate);
            let band: Vec<f32> = clip.samples.iter().map(|&s| bp.process(s)).collect();
            f.push((rms(&band) / total + 1e-4).ln());
            frames_by_band.push(band.chunks(400).map(rms).collect::<Vec<f32>>());
        }
        for group in [0..5, 5..11, 11..16] {
            let frames: Vec<f32> = (0..frames_by_band[0].len())
                .map(|i| group.clone().map(|k| frames_by_band[k][i]).sum::<f32>())
                .collect();
            let mean = frames.iter().sum::<f32>() / frames.len() as f32;
            let var =
                frames.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / frames.len() as f32;
            f.push(var.sqrt() / mean.max(1e-6));
        }
        let frames: Vec<f32> = clip.samples.chunks(400).map(rms).collect();
        let loudest = frames.iter().cloned().fold(0f32, f32::max).max(1e-6);
        f.push(
            frames.iter().filter(|&&x| x < 0.05 * loudest).count() as f32 / frames.len() as f32
                * 3.0,
        );
        f
    }

    #[test]
    fn goal_has_shape_range_and_distance_scaling() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for c in ObjectCategory::ALL {
            let near = audio_goal(c, GoalSplit::Train, 0.5, &mut rng);
            assert_eq!(near.sample_rate, SAMPLE_RATE);
            assert_eq!(near.samples.len(), CLIP_SAMPLES);
            assert!((near.seconds() - 4.0).abs() < 1e-6);
            assert!(near.samples.iter().all(|s| s.is_finite() && s.abs() <= 1.0));
            assert!(rms(&near.samples) > 0.01, "{c}: rms {}", rms(&near.samples));
        }
        let source = source_clip(ObjectCategory::Tv, 0);
        let a = cut_clip(&source, 1000, loudness_gain(1.0));
        let b = cut_clip(&source, 1000, loudness_gain(4.0));
        assert!((rms(&b.samples) * 4.0 - rms(&a.samples)).abs() < 1e-4);
    }

    #[test]
    fn sources_are_deterministic_and_splits_disjoint() {
        let a = source_clip(ObjectCategory::Chair, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(super::super::stable_hash(b"audio/chair/3"));
        let mut again = synth::synthesize(
            ObjectCategory::Chair,
            a.samples.len(),
            SAMPLE_RATE as f32,
            &mut rng,
        );
        dsp::normalize_peak(&mut again, SOURCE_PEAK);
        assert_eq!(a.samples, again);
        let train = source_indices(GoalSplit::Train);
        let test = source_indices(GoalSplit::Test);
        assert!(train.end <= test.start && !test.is_empty());
        // Different indices are different recordings.
        assert_ne!(
            source_clip(ObjectCategory::Chair, 3).samples,
            source_clip(ObjectCategory::Chair, 8).samples
        );
        // Test goals come only from test sources: every test goal matches a window of a test source.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let g = audio_goal(ObjectCategory::Bed, GoalSplit::Test, 1.0, &mut rng);
        let found = test.clone().any(|i| {
            let s = source_clip(ObjectCategory::Bed, i);
            s.samples
                .windows(8)
                .position(|w| w == &g.samples[..8])
                .is_some()
        });
        assert!(found);
    }

    #[test]
    fn categories_sound_distinct() {
        // 3-nearest-neighbour on timbre prints: clips cut from train sources are the references,
        // clips from the held-out test sources must be recognised.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let train: Vec<(usize, Vec<f32>)> = ObjectCategory::ALL
            .iter()
            .flat_map(|&c| (0..24).map(move |_| c.index()))
            .collect::<Vec<_>>()
            .into_iter()
            .map(|c| {
                (
                    c,
                    features(&audio_goal(
                        ObjectCategory::ALL[c],
                        GoalSplit::Train,
                        1.0,
                        &mut rng,
                    )),
                )
            })
            .collect();
        let dims = train[0].1.len();
        let n = train.len() as f32;
        let mean: Vec<f32> = (0..dims)
            .map(|k| train.iter().map(|(_, f)| f[k]).sum::<f32>() / n)
            .collect();
        let std: Vec<f32> = (0..dims)
            .map(|k| {
                (train
                    .iter()
                    .map(|(_, f)| (f[k] - mean[k]).powi(2))
                    .sum::<f32>()
                    / n)
                    .sqrt()
                    .max(1e-3)
            })
            .collect();
        let z = |f: &[f32]| -> Vec<f32> {
            f.iter()
                .enumerate()
                .map(|(k, x)| (x - mean[k]) / std[k])
                .collect()
        };
        let train: Vec<(usize, Vec<f32>)> = train.iter().map(|(c, f)| (*c, z(f))).collect();
        let mut correct = 0;
        let mut total = 0;
        for &c in &ObjectCategory::ALL {
            for _ in 0..5 {
                let f = z(&features(&audio_goal(c, GoalSplit::Test, 1.0, &mut rng)));
                // 3 nearest neighbours vote.
                let mut d: Vec<(f32, usize)> = train
                    .iter()
                    .map(|(tc, tf)| {
                        (
                            f.iter().zip(tf).map(|(x, y)| (x - y).powi(2)).sum::<f32>(),
                            *tc,
                        )
                    })
                    .collect();
                d.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut votes = [0usize; 6];
                d.iter().take(3).for_each(|&(_, tc)| votes[tc] += 1);
                let best = (0..6)
                    .max_by_key(|&k| {
                        (
                            votes[k],
                            std::cmp::Reverse((d.iter().position(|x| x.1 == k)).unwrap_or(99)),
                        )
                    })
                    .unwrap();
                if best != c.index() {
                    eprintln!("{c} heard as {}", ObjectCategory::ALL[best]);
                }
                correct += (best == c.index()) as usize;
                total += 1;
            }
        }
        assert!(
            correct * 10 >= total * 9,
            "{correct}/{total} held-out clips recognised"
        );
    }
}
