//! ROS messages → the agent library's inputs (frames, goals) and its outputs → NavAction. Every
//! malformed message becomes an error naming the field and value.

use crate::agent::AgentStep;
use crate::frame::Frame;
use crate::goal::{AudioClip, Goal};
use anyhow::{bail, Result};
use zsel_msgs::sensor_msgs::Image;
use zsel_msgs::std_msgs::Header;
use zsel_msgs::{AudioClip as AudioClipMsg, GoalModality, NavAction};

/// A sensor_msgs/Image as a validated frame borrowing the message's pixels.
pub fn frame_from_image(image: &Image) -> Result<Frame<'_>> {
    if image.is_bigendian > 1 {
        bail!("is_bigendian must be 0 or 1, got {}", image.is_bigendian);
    }
    Frame::from_ros(
        image.width,
        image.height,
        image.step,
        &image.encoding,
        &image.data,
    )
}

/// An image-like goal (image, sketch or edgemap) from its message.
pub fn image_goal(modality: GoalModality, image: &Image) -> Result<Goal<'_>> {
    let frame = frame_from_image(image)?;
    Ok(match modality {
        GoalModality::Image => Goal::Image(frame),
        GoalModality::Sketch => Goal::Sketch(frame),
        GoalModality::Edgemap => Goal::Edgemap(frame),
        m => bail!("a {m} goal is not an image"),
    })
}

/// An audio goal from zsel_msgs/AudioClip: interleaved channels are averaged to mono.
pub fn audio_goal(clip: &AudioClipMsg) -> Result<Goal<'static>> {
    if clip.channels == 0 {
        bail!("audio clip has 0 channels");
    }
    if clip.samples.is_empty() {
        bail!("audio clip has no samples");
    }
    let ch = clip.channels as usize;
    if !clip.samples.len().is_multiple_of(ch) {
        bail!(
            "audio clip has {} samples, not a multiple of its {ch} channels",
            clip.samples.len()
        );
    }
    let samples = clip
        .samples
        .chunks(ch)
        .map(|frame| frame.iter().sum::<f32>() / ch as f32)
        .collect();
    Ok(Goal::Audio(AudioClip {
        samples,
        sample_rate: clip.sample_rate,
    }))
}

/// A label goal from std_msgs/String (synonyms are resolved by the label encoder).
pub fn label_goal(text: &str) -> Result<Goal<'static>> {
    if text.trim().is_empty() {
        bail!("label goal is empty");
    }
    Ok(Goal::Label(text.to_string()))
}

/// The NavAction answering the frame with `header`.
pub fn nav_action(
    header: &Header,
    step: &AgentStep,
    steps: u32,
    modality: GoalModality,
) -> NavAction {
    NavAction::new(
        header.clone(),
        step.action,
        step.probabilities,
        step.value,
        steps,
        modality,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, enc: &str, step: u32, len: usize) -> Image {
        Image {
            header: Header::default(),
            height: h,
            width: w,
            encoding: enc.into(),
            is_bigendian: 0,
            step,
            data: vec![0; len],
        }
    }

    #[test]
    fn malformed_images_are_errors_naming_the_problem() {
        assert!(frame_from_image(&image(4, 2, "rgb8", 12, 24)).is_ok());
        let e = frame_from_image(&image(4, 2, "yuv422", 8, 16))
            .unwrap_err()
            .to_string();
        assert!(e.contains("yuv422"), "{e}");
        let e = frame_from_image(&image(0, 0, "rgb8", 0, 0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("0x0"), "{e}");
        let e = frame_from_image(&image(4, 2, "rgb8", 12, 10))
            .unwrap_err()
            .to_string();
        assert!(e.contains("10 bytes"), "{e}");
        assert!(image_goal(GoalModality::Label, &image(4, 2, "rgb8", 12, 24)).is_err());
    }

    #[test]
    fn audio_is_downmixed_and_checked() {
        let clip = AudioClipMsg {
            header: Header::default(),
            sample_rate: 8000,
            channels: 2,
            samples: vec![1.0, 0.0, 0.5, 0.5],
        };
        match audio_goal(&clip).unwrap() {
            Goal::Audio(a) => {
                assert_eq!(a.samples, vec![0.5, 0.5]);
                assert_eq!(a.sample_rate, 8000);
            }
            g => panic!("{g:?}"),
        }
        let odd = AudioClipMsg {
            samples: vec![0.0; 3],
            ..clip.clone()
        };
        assert!(audio_goal(&odd)
            .unwrap_err()
            .to_string()
            .contains("multiple"));
        let mute = AudioClipMsg {
            channels: 0,
            ..clip.clone()
        };
        assert!(audio_goal(&mute).is_err());
        assert!(label_goal("  ").is_err());
    }
}
