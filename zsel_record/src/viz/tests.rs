//! Checks of the data conversions behind the rerun log calls, and a saved recording.

use super::*;

#[test]
fn a_tone_peaks_in_its_frequency_bin() {
    let sr = 16_000;
    let tone: Vec<f32> = (0..sr)
        .map(|i| (2.0 * std::f32::consts::PI * 1000.0 * i as f32 / sr as f32).sin())
        .collect();
    let spec = spectrogram(&tone, sr);
    assert_eq!((spec.frames, spec.bins), (98, 201));
    // 400-sample windows at 16 kHz: 40 Hz per bin, 1 kHz is bin 25.
    let frame = &spec.db[50 * spec.bins..51 * spec.bins];
    let peak = frame
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    assert_eq!(peak, 25);
    let img = spec.to_l8_image();
    assert_eq!(img.len(), 98 * 201);
    // Highest frequency on top: the 1 kHz row (200 − 25) is the brightest.
    assert_eq!(img[(200 - 25) * 98 + 50], 255);
}

#[test]
fn waveform_keeps_peaks_and_bad_audio_is_refused() {
    let mut clip = vec![0.0f32; 10_000];
    clip[1234] = -0.9;
    let wave = audio::waveform(&clip, 10_000, 100);
    assert_eq!(wave.len(), 100);
    assert!(wave.iter().any(|p| (p[1] - 90.0).abs() < 1e-3));
    assert!(wave.last().unwrap()[0] < 1000.0);
    assert_eq!(
        audio::mono(&[1.0, 3.0, 2.0, 2.0], 2).unwrap(),
        vec![2.0, 2.0]
    );
    assert!(audio::mono(&[1.0, 2.0, 3.0], 2)
        .unwrap_err()
        .contains("3 samples"));
    assert!(audio::mono(&[f32::NAN], 1)
        .unwrap_err()
        .contains("not finite"));
}

#[test]
fn images_are_checked_and_repacked() {
    let data: Vec<u8> = (0..16).collect();
    // 2x2 rgb8 with 2 bytes of row padding.
    let padded = VizImage {
        width: 2,
        height: 2,
        encoding: "rgb8",
        step: 8,
        data: &data,
    };
    assert!(padded.rerun_image("camera").is_ok());
    let short = VizImage {
        data: &data[..10],
        ..padded
    };
    assert!(short
        .rerun_image("camera")
        .unwrap_err()
        .to_string()
        .contains("needs 14 bytes"));
    let narrow = VizImage { step: 5, ..padded };
    assert!(narrow
        .rerun_image("camera")
        .unwrap_err()
        .to_string()
        .contains("step 5"));
    let yuv = VizImage {
        encoding: "yuv422",
        ..padded
    };
    assert!(yuv
        .rerun_image("camera")
        .unwrap_err()
        .to_string()
        .contains("yuv422"));
    let empty = VizImage { width: 0, ..padded };
    assert!(empty.rerun_image("camera").is_err());
}

#[test]
fn from_arg_refuses_unknown_targets() {
    let err = Viz::from_arg("out.txt").err().unwrap().to_string();
    assert!(err.contains("out.txt") && err.contains(".rrd"), "{err}");
}

#[test]
fn a_saved_recording_is_written() {
    let path = std::env::temp_dir().join(format!("zsel_viz_unit_{}.rrd", std::process::id()));
    let viz = Viz::save(&path).unwrap();
    viz.set_step(0, 0);
    let rgb = vec![128u8; 8 * 8 * 3];
    viz.log_frame(&VizImage::rgb8(8, 8, &rgb)).unwrap();
    viz.log_goal(&VizGoal::Label("chair")).unwrap();
    viz.log_step(&VizStep {
        probabilities: [0.1, 0.6, 0.2, 0.1],
        value: 0.5,
        action: Action::MoveForward,
    })
    .unwrap();
    viz.log_episode_metrics(0, &[("success", 1.0), ("spl", 0.75)])
        .unwrap();
    assert!(viz.log_episode_metrics(0, &[("a/b", 1.0)]).is_err());
    viz.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(
        bytes.len() > 100 && bytes.starts_with(b"RRF2"),
        "{} bytes, starts {:?}",
        bytes.len(),
        &bytes[..4.min(bytes.len())]
    );
}
