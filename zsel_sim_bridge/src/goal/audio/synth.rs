//! Deterministic sound synthesizers, one per ObjectNav category, each with its own character:
//! tv speech and music, toilet flush and refill, chair creaks and knocks, bed spring creaks and
//! twangs, couch cushion thumps and fabric rustle, potted-plant leaf rustle and water drips.

use super::dsp::{attack_decay, gaussian, hann, rms, Biquad};
use rand::Rng;
use std::f32::consts::PI;
use zsel_msgs::vocab::ObjectCategory;

/// Synthesizes `n` samples at `rate` Hz of the category's sound, drawing all variation from `rng`.
pub fn synthesize(category: ObjectCategory, n: usize, rate: f32, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = vec![0f32; n];
    match category {
        ObjectCategory::Tv => tv(&mut out, rate, rng),
        ObjectCategory::Toilet => toilet(&mut out, rate, rng),
        ObjectCategory::Chair => chair(&mut out, rate, rng),
        ObjectCategory::Bed => bed(&mut out, rate, rng),
        ObjectCategory::Couch => couch(&mut out, rate, rng),
        ObjectCategory::PottedPlant => plant(&mut out, rate, rng),
    }
    // A faint room-noise floor so no clip is digitally silent.
    for s in out.iter_mut() {
        *s += 0.002 * gaussian(rng);
    }
    out
}

fn secs(t: f32, rate: f32) -> usize {
    (t * rate).max(0.0) as usize
}

/// Adds `f(i)` for i in 0..len at `start`, clipped to the buffer.
fn add(out: &mut [f32], start: usize, len: usize, mut f: impl FnMut(usize) -> f32) {
    let end = (start + len).min(out.len());
    for (i, s) in out[start.min(end)..end].iter_mut().enumerate() {
        *s += f(i);
    }
}

/// TV: alternating speech (voiced pulses through vowel formants, syllable rhythm, fricatives) and
/// music (harmonic notes on a beat), over a faint hiss.
fn tv(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let f0: f32 = rng.random_range(95.0..220.0);
    let tempo: f32 = rng.random_range(90.0..140.0);
    let mut t = secs(rng.random_range(0.0..0.3), rate);
    while t < n {
        let len = secs(rng.random_range(1.0..3.0), rate);
        // Each programme segment at its own loudness (RMS), so speech is as loud as music.
        let mut segment = vec![0f32; len + secs(0.5, rate)];
        if rng.random_bool(0.65) {
            speech(&mut segment, 0, len, f0, rate, rng);
        } else {
            music(&mut segment, 0, len, tempo, rate, rng);
        }
        let level = rng.random_range(0.1..0.2) / rms(&segment).max(1e-6);
        segment.iter_mut().for_each(|x| *x *= level);
        add(out, t, segment.len(), |i| segment[i]);
        t += len + secs(rng.random_range(0.05..0.3), rate);
    }
    let mut hiss = Biquad::highpass(4000.0, 0.7, rate);
    for s in out.iter_mut() {
        *s += 0.01 * hiss.process(gaussian(rng));
    }
}

const VOWELS: [[f32; 3]; 5] = [
    [730.0, 1090.0, 2440.0], // a
    [530.0, 1840.0, 2480.0], // e
    [270.0, 2290.0, 3010.0], // i
    [570.0, 840.0, 2410.0],  // o
    [300.0, 870.0, 2240.0],  // u
];

fn speech(out: &mut [f32], start: usize, len: usize, f0: f32, rate: f32, rng: &mut impl Rng) {
    let mut t = start;
    let end = (start + len).min(out.len());
    let mut syllables_left = rng.random_range(2..5);
    while t < end {
        let dur = secs(rng.random_range(0.12..0.3), rate);
        let v = VOWELS[rng.random_range(0..VOWELS.len())];
        let mut formants: Vec<(Biquad, f32)> = v
            .iter()
            .zip([1.0, 0.5, 0.25])
            .map(|(&f, g)| (Biquad::bandpass(f, f / 90.0, rate), g))
            .collect();
        let pitch = f0 * rng.random_range(0.85..1.2);
        let glide = rng.random_range(-0.2..0.15);
        let mut phase = 0f32;
        if rng.random_bool(0.6) {
            // A fricative onset (s, sh, f): high-passed noise.
            let mut hp = Biquad::highpass(rng.random_range(2500.0..5000.0), 0.7, rate);
            let flen = secs(rng.random_range(0.03..0.08), rate);
            add(out, t, flen, |i| {
                0.25 * hann(i as f32 / flen as f32) * hp.process(gaussian(rng))
            });
            t += flen;
        }
        add(out, t, dur, |i| {
            let u = i as f32 / dur as f32;
            let f = pitch * (1.0 + glide * u);
            phase += f / rate;
            let pulse = if phase >= 1.0 {
                phase -= 1.0;
                1.0
            } else {
                0.0
            };
            let voiced: f32 = formants
                .iter_mut()
                .map(|(bq, g)| *g * bq.process(pulse))
                .sum();
            3.0 * hann(u) * voiced
        });
        t += dur;
        syllables_left -= 1;
        if syllables_left == 0 {
            t += secs(rng.random_range(0.08..0.25), rate);
            syllables_left = rng.random_range(2..5);
        }
    }
}

fn music(out: &mut [f32], start: usize, len: usize, tempo: f32, rate: f32, rng: &mut impl Rng) {
    let beat = secs(60.0 / tempo, rate).max(1);
    let root: f32 = rng.random_range(196.0..330.0);
    let scale = [0.0f32, 2.0, 4.0, 7.0, 9.0, 12.0];
    let mut t = start;
    let end = (start + len).min(out.len());
    let mut k = 0;
    while t < end {
        let note = root * 2f32.powf(scale[rng.random_range(0..scale.len())] / 12.0);
        let dur = beat * rng.random_range(1..3) / 2 + 1;
        add(out, t, dur, |i| {
            let ts = i as f32 / rate;
            let tone: f32 = (1..=5)
                .map(|h| (2.0 * PI * note * h as f32 * ts).sin() / h as f32)
                .sum();
            0.3 * attack_decay(ts, 0.01, 0.25) * tone
        });
        if k % 2 == 0 {
            let bass = root / 2.0;
            add(out, t, beat, |i| {
                let ts = i as f32 / rate;
                0.35 * attack_decay(ts, 0.005, 0.2) * (2.0 * PI * bass * ts).sin()
            });
            let mut hp = Biquad::highpass(6000.0, 0.7, rate);
            let tick = secs(0.02, rate);
            add(out, t, tick, |i| {
                0.2 * (1.0 - i as f32 / tick as f32) * hp.process(gaussian(rng))
            });
        }
        t += dur;
        k += 1;
    }
}

/// Toilet: a roaring flush with gurgling drain and bubbles, then the tank's refill hiss.
fn toilet(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let mut t = secs(rng.random_range(0.0..1.5), rate);
    while t < n {
        let flush = rng.random_range(3.0..5.0f32);
        let refill = rng.random_range(1.5..3.0f32);
        // The flush: a low roar that bursts in and decays, a bright splash at the start and a
        // gurgling drain rumble.
        let mut roar = Biquad::bandpass(rng.random_range(200.0..450.0), 0.5, rate);
        let mut splash = Biquad::highpass(1500.0, 0.7, rate);
        let mut rumble = Biquad::lowpass(250.0, 0.7, rate);
        let tau = rng.random_range(0.8..1.6f32);
        let gurgle_rate = rng.random_range(4.0..9.0f32);
        let mut gurgle_phase = 0f32;
        let flen = secs(flush, rate);
        add(out, t, flen, |i| {
            let ts = i as f32 / rate;
            let env = (ts / 0.08).min(1.0)
                * (0.25 + 0.75 * (-ts / tau).exp())
                * ((flush - ts) / 0.5).min(1.0);
            gurgle_phase += gurgle_rate * (1.0 + 0.3 * (ts * 1.7).sin()) / rate;
            let gurgle = 0.5 + 0.5 * (2.0 * PI * gurgle_phase).sin();
            env * (0.8 * roar.process(gaussian(rng)) + 0.6 * gurgle * rumble.process(gaussian(rng)))
                + 0.3 * (-ts / 0.4).exp() * splash.process(gaussian(rng))
        });
        // Bubbles while draining: short rising chirps.
        let bubbles = rng.random_range(10..25);
        for _ in 0..bubbles {
            let at = t + secs(rng.random_range(flush * 0.4..flush), rate);
            let f = rng.random_range(300.0..800.0f32);
            let blen = secs(0.04, rate);
            let mut phase = 0f32;
            add(out, at, blen, |i| {
                let ts = i as f32 / rate;
                phase += f * (1.0 + 8.0 * ts) / rate;
                0.25 * attack_decay(ts, 0.002, 0.012) * (2.0 * PI * phase).sin()
            });
        }
        t += flen;
        // Refill: water running into the tank, a narrow band of noise whose resonance rises as
        // the tank fills, over a low flow rumble.
        let f_start = rng.random_range(350.0..600.0f32);
        let mut flow = Biquad::lowpass(400.0, 0.7, rate);
        let rlen = secs(refill, rate);
        let mut last = f_start;
        let mut fill = Biquad::bandpass(f_start, 6.0, rate);
        add(out, t, rlen, |i| {
            let ts = i as f32 / rate;
            let f = f_start * (1.0 + 1.2 * ts / refill);
            if (f - last).abs() > 5.0 {
                // Retune in steps; the filter keeps its state so the sweep stays smooth.
                let mut next = Biquad::bandpass(f, 6.0, rate);
                next.copy_state(&fill);
                fill = next;
                last = f;
            }
            let env = (ts / 0.5).min(1.0) * ((refill - ts) / 0.5).min(1.0);
            env * (0.3 * fill.process(gaussian(rng)) + 0.2 * flow.process(gaussian(rng)))
        });
        t += rlen + secs(rng.random_range(0.3..1.0), rate);
    }
}

/// A stick-slip creak: an impulse train whose rate sweeps, ringing a resonant body.
#[allow(clippy::too_many_arguments)]
fn creak(
    out: &mut [f32],
    at: usize,
    dur: f32,
    rates: (f32, f32),
    res: f32,
    q: f32,
    gain: f32,
    rate: f32,
    rng: &mut impl Rng,
) {
    let mut body = [
        Biquad::bandpass(res, q, rate),
        Biquad::bandpass(res * 2.3, q, rate),
    ];
    let len = secs(dur, rate);
    let mut phase = 0f32;
    add(out, at, len, |i| {
        let u = i as f32 / len as f32;
        phase += (rates.0 + (rates.1 - rates.0) * u) / rate;
        let pulse = if phase >= 1.0 {
            phase -= 1.0;
            rng.random_range(0.6..1.0)
        } else {
            0.0
        };
        gain * hann(u) * (body[0].process(pulse) + 0.5 * body[1].process(pulse)) * q
    });
}

/// Chair: short bright creaks of wood, now and then a knock of a leg on the floor.
fn chair(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let res = rng.random_range(700.0..1500.0f32);
    let mut t = secs(rng.random_range(0.0..0.5), rate);
    while t < n {
        if rng.random_bool(0.75) {
            let r0 = rng.random_range(25.0..60.0);
            let r1 = rng.random_range(80.0..200.0);
            let rates = if rng.random_bool(0.5) {
                (r0, r1)
            } else {
                (r1, r0)
            };
            let dur = rng.random_range(0.15..0.5);
            creak(
                out,
                t,
                dur,
                rates,
                res * rng.random_range(0.9..1.1),
                rng.random_range(12.0..25.0),
                1.2,
                rate,
                rng,
            );
        } else {
            let f = rng.random_range(180.0..350.0f32);
            let len = secs(0.08, rate);
            add(out, t, len, |i| {
                let ts = i as f32 / rate;
                0.4 * attack_decay(ts, 0.001, 0.02)
                    * ((2.0 * PI * f * ts).sin() + 0.3 * gaussian(rng))
            });
        }
        t += secs(rng.random_range(0.3..1.5), rate);
    }
}

/// Bed: slow low creaks in bouncing pairs, spring twangs and soft mattress thumps.
fn bed(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let res = rng.random_range(250.0..550.0f32);
    let spring = rng.random_range(300.0..700.0f32);
    let mut t = secs(rng.random_range(0.0..0.5), rate);
    while t < n {
        let bounces = rng.random_range(2..5);
        let period = rng.random_range(0.5..0.8f32);
        for b in 0..bounces {
            let at = t + secs(b as f32 * period, rate);
            let dur = rng.random_range(0.3..0.6);
            let rates = (rng.random_range(15.0..30.0), rng.random_range(35.0..60.0));
            creak(
                out,
                at,
                dur,
                rates,
                res * rng.random_range(0.9..1.1),
                rng.random_range(8.0..15.0),
                0.5,
                rate,
                rng,
            );
            if rng.random_bool(0.6) {
                let f = spring * rng.random_range(0.95..1.05);
                let len = secs(0.5, rate);
                add(out, at, len, |i| {
                    let ts = i as f32 / rate;
                    let wobble = 1.0 + 0.01 * (2.0 * PI * 6.0 * ts).sin();
                    let tone = (2.0 * PI * f * wobble * ts).sin()
                        + 0.5 * (2.0 * PI * 2.76 * f * ts).sin()
                        + 0.25 * (2.0 * PI * 5.4 * f * ts).sin();
                    0.15 * attack_decay(ts, 0.003, 0.25) * tone
                });
            }
            let mut lp = Biquad::lowpass(150.0, 0.7, rate);
            let len = secs(0.1, rate);
            add(out, at, len, |i| {
                1.2 * hann(i as f32 / len as f32) * lp.process(gaussian(rng))
            });
        }
        t += secs(bounces as f32 * period + rng.random_range(0.4..1.5), rate);
    }
}

/// Couch: deep cushion thumps with a puff of air, and grainy fabric rustle.
fn couch(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let mut t = secs(rng.random_range(0.0..0.4), rate);
    while t < n {
        if rng.random_bool(0.5) {
            let f = rng.random_range(45.0..90.0f32);
            let tau = rng.random_range(0.08..0.15);
            let len = secs(0.5, rate);
            let mut lp = Biquad::lowpass(400.0, 0.7, rate);
            let mut phase = 0f32;
            add(out, t, len, |i| {
                let ts = i as f32 / rate;
                phase += f * (1.0 - 0.4 * (ts / 0.5)) / rate;
                attack_decay(ts, 0.005, tau)
                    * ((2.0 * PI * phase).sin() + 1.5 * lp.process(gaussian(rng)))
            });
            let mut air = Biquad::lowpass(800.0, 0.7, rate);
            let alen = secs(0.3, rate);
            add(out, t + secs(0.03, rate), alen, |i| {
                0.4 * hann(i as f32 / alen as f32) * air.process(gaussian(rng))
            });
            t += len;
        } else {
            let seg = rng.random_range(0.3..1.2f32);
            let density = rng.random_range(80.0..200.0f32);
            let grains = (seg * density) as usize;
            for _ in 0..grains {
                let at = t + secs(rng.random_range(0.0..seg), rate);
                let glen = secs(rng.random_range(0.003..0.01), rate).max(2);
                let mut bp = Biquad::bandpass(rng.random_range(1500.0..4000.0), 1.5, rate);
                let amp = rng.random_range(0.1..0.5) * hann(((at - t) as f32 / rate) / seg);
                add(out, at, glen, |i| {
                    amp * hann(i as f32 / glen as f32) * bp.process(gaussian(rng))
                });
            }
            t += secs(seg, rate);
        }
        t += secs(rng.random_range(0.2..1.0), rate);
    }
}

/// Potted plant: gusty high leaf rustle with crackles, and water dripping into the pot.
fn plant(out: &mut [f32], rate: f32, rng: &mut impl Rng) {
    let n = out.len();
    let mut hp = Biquad::highpass(3000.0, 0.7, rate);
    let mut crackle = Biquad::bandpass(5000.0, 2.0, rate);
    let gust_rate = rng.random_range(0.2..1.0f32);
    let gust_phase = rng.random_range(0.0..1.0f32);
    for (i, s) in out.iter_mut().enumerate() {
        let ts = i as f32 / rate;
        let gust = (0.5 + 0.5 * (2.0 * PI * (gust_rate * ts + gust_phase)).sin()).powi(2);
        let impulse = if rng.random_bool(0.02) {
            rng.random_range(-1.0..1.0)
        } else {
            0.0
        };
        *s += gust * (0.12 * hp.process(gaussian(rng)) + 1.5 * crackle.process(impulse));
    }
    let mut t = secs(rng.random_range(0.0..0.6), rate);
    let base = rng.random_range(900.0..2200.0f32);
    while t < n {
        for echo in 0..(1 + rng.random_bool(0.4) as usize) {
            let f0 = base * rng.random_range(0.85..1.15) * if echo == 1 { 1.3 } else { 1.0 };
            let tau = rng.random_range(0.03..0.06);
            let amp = if echo == 1 { 0.3 } else { 0.7 };
            let at = t + echo * secs(rng.random_range(0.06..0.12), rate);
            let len = secs(0.25, rate);
            let mut phase = 0f32;
            add(out, at, len, |i| {
                let ts = i as f32 / rate;
                let f = f0 * (1.0 + 0.6 * (ts / 0.025).min(1.0));
                phase += f / rate;
                amp * attack_decay(ts, 0.001, tau) * (2.0 * PI * phase).sin()
            });
        }
        t += secs(rng.random_range(0.4..1.2), rate);
    }
}
