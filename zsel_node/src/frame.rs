//! Camera frames as they arrive (ROS sensor_msgs/Image layout: width, height, row stride `step`,
//! encoding) and their conversion to the encoders' input: RGB, centre-cropped to a square and
//! resized to the model's resolution, as f32 pixel values 0..255 in CHW order.

use anyhow::{bail, Result};
use candle_core::{Device, Tensor};
use std::borrow::Cow;

/// Largest accepted side, to reject corrupt headers before allocating.
pub const MAX_SIDE: u32 = 16384;

/// Pixel layouts accepted (the ROS `encoding` strings).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PixelEncoding {
    Rgb8,
    Bgr8,
    Rgba8,
    Bgra8,
    Mono8,
}

impl PixelEncoding {
    /// Every accepted encoding.
    pub const ALL: [PixelEncoding; 5] = [
        PixelEncoding::Rgb8,
        PixelEncoding::Bgr8,
        PixelEncoding::Rgba8,
        PixelEncoding::Bgra8,
        PixelEncoding::Mono8,
    ];

    /// The ROS name (`rgb8`, ...).
    pub fn name(self) -> &'static str {
        match self {
            PixelEncoding::Rgb8 => "rgb8",
            PixelEncoding::Bgr8 => "bgr8",
            PixelEncoding::Rgba8 => "rgba8",
            PixelEncoding::Bgra8 => "bgra8",
            PixelEncoding::Mono8 => "mono8",
        }
    }

    /// Parses a ROS encoding name; the error names it and lists the accepted ones.
    pub fn parse(name: &str) -> Result<PixelEncoding> {
        let key = name.trim().to_ascii_lowercase();
        match PixelEncoding::ALL.into_iter().find(|e| e.name() == key) {
            Some(e) => Ok(e),
            None => bail!(
                "unsupported image encoding {name:?}; accepted: {}",
                PixelEncoding::ALL.map(|e| e.name()).join(", ")
            ),
        }
    }

    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelEncoding::Rgb8 | PixelEncoding::Bgr8 => 3,
            PixelEncoding::Rgba8 | PixelEncoding::Bgra8 => 4,
            PixelEncoding::Mono8 => 1,
        }
    }

    /// Byte offsets of red, green and blue within a pixel.
    fn rgb_offsets(self) -> [usize; 3] {
        match self {
            PixelEncoding::Rgb8 | PixelEncoding::Rgba8 => [0, 1, 2],
            PixelEncoding::Bgr8 | PixelEncoding::Bgra8 => [2, 1, 0],
            PixelEncoding::Mono8 => [0, 0, 0],
        }
    }
}

/// A validated image: `height` rows of `step` bytes, each starting with `width` pixels.
#[derive(Clone, PartialEq)]
pub struct Frame<'a> {
    width: u32,
    height: u32,
    step: u32,
    encoding: PixelEncoding,
    data: Cow<'a, [u8]>,
}

impl std::fmt::Debug for Frame<'_> {
    /// Layout and size only: a frame's bytes would flood logs.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Frame({}x{} {}, step {}, {} bytes)",
            self.width,
            self.height,
            self.encoding.name(),
            self.step,
            self.data.len()
        )
    }
}

impl<'a> Frame<'a> {
    /// Checks the layout; a bad size, stride or buffer length is an error naming the values.
    pub fn new(
        width: u32,
        height: u32,
        step: u32,
        encoding: PixelEncoding,
        data: impl Into<Cow<'a, [u8]>>,
    ) -> Result<Self> {
        let data = data.into();
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            bail!("image size {width}x{height} must be between 1x1 and {MAX_SIDE}x{MAX_SIDE}")
        }
        let row = width as usize * encoding.bytes_per_pixel();
        if (step as usize) < row {
            bail!(
                "image step {step} is shorter than a row of {width} {} pixels ({row} bytes)",
                encoding.name()
            )
        }
        let needed = step as usize * (height as usize - 1) + row;
        if data.len() < needed {
            bail!(
                "image data has {} bytes but {width}x{height} {} with step {step} needs {needed}",
                data.len(),
                encoding.name()
            )
        }
        Ok(Frame {
            width,
            height,
            step,
            encoding,
            data,
        })
    }

    /// A tightly packed frame (step = width × bytes per pixel).
    pub fn packed(
        width: u32,
        height: u32,
        encoding: PixelEncoding,
        data: impl Into<Cow<'a, [u8]>>,
    ) -> Result<Self> {
        let step = width.saturating_mul(encoding.bytes_per_pixel() as u32);
        Frame::new(width, height, step, encoding, data)
    }

    /// From ROS fields, parsing the encoding string.
    pub fn from_ros(
        width: u32,
        height: u32,
        step: u32,
        encoding: &str,
        data: &'a [u8],
    ) -> Result<Self> {
        Frame::new(width, height, step, PixelEncoding::parse(encoding)?, data)
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Row stride in bytes.
    pub fn step(&self) -> u32 {
        self.step
    }

    /// Pixel layout.
    pub fn encoding(&self) -> PixelEncoding {
        self.encoding
    }

    /// The raw bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// A copy that owns its bytes (to keep a goal image beyond the message).
    pub fn into_owned(self) -> Frame<'static> {
        let Frame {
            width,
            height,
            step,
            encoding,
            data,
        } = self;
        Frame {
            width,
            height,
            step,
            encoding,
            data: Cow::Owned(data.into_owned()),
        }
    }

    /// RGB at `resolution`² after a centre crop to a square, as CHW f32 0..255. Downscaling
    /// averages each output pixel's source box (no aliasing); upscaling is bilinear.
    pub fn to_rgb_chw(&self, resolution: usize) -> Result<Vec<f32>> {
        if resolution == 0 || resolution > MAX_SIDE as usize {
            bail!("target resolution {resolution} must be between 1 and {MAX_SIDE}")
        }
        let side = self.width.min(self.height) as usize;
        let x0 = (self.width as usize - side) / 2;
        let y0 = (self.height as usize - side) / 2;
        let xs = axis_taps(side, resolution, x0);
        let ys = axis_taps(side, resolution, y0);
        let bpp = self.encoding.bytes_per_pixel();
        let offsets = self.encoding.rgb_offsets();
        let plane = resolution * resolution;
        let mut out = vec![0f32; 3 * plane];
        if side == resolution {
            // Already the model's size (the simulator's case): crop and de-interleave only.
            for y in 0..side {
                let row = &self.data[(y0 + y) * self.step as usize + x0 * bpp..];
                for x in 0..side {
                    let px = &row[x * bpp..];
                    for (c, &off) in offsets.iter().enumerate() {
                        out[c * plane + y * side + x] = px[off] as f32;
                    }
                }
            }
            return Ok(out);
        }
        let mut row_acc = vec![[0f32; 3]; resolution];
        for (oy, ytaps) in ys.iter().enumerate() {
            row_acc.iter_mut().for_each(|a| *a = [0.0; 3]);
            for &(sy, wy) in ytaps {
                let row = &self.data[sy * self.step as usize..];
                for (ox, xtaps) in xs.iter().enumerate() {
                    let acc = &mut row_acc[ox];
                    for &(sx, wx) in xtaps {
                        let px = &row[sx * bpp..];
                        let w = wx * wy;
                        for (c, &off) in offsets.iter().enumerate() {
                            acc[c] += w * px[off] as f32;
                        }
                    }
                }
            }
            for (ox, acc) in row_acc.iter().enumerate() {
                for c in 0..3 {
                    out[c * plane + oy * resolution + ox] = acc[c];
                }
            }
        }
        Ok(out)
    }

    /// [3, resolution, resolution] tensor (0..255) for the encoders.
    pub fn to_tensor(&self, resolution: usize, device: &Device) -> Result<Tensor> {
        Ok(Tensor::from_vec(
            self.to_rgb_chw(resolution)?,
            (3, resolution, resolution),
            device,
        )?)
    }

    /// One grey channel [1, resolution, resolution] (mean of R, G, B), e.g. for edgemaps.
    pub fn to_gray_chw(&self, resolution: usize) -> Result<Vec<f32>> {
        let rgb = self.to_rgb_chw(resolution)?;
        let plane = resolution * resolution;
        Ok((0..plane)
            .map(|i| (rgb[i] + rgb[plane + i] + rgb[2 * plane + i]) / 3.0)
            .collect())
    }
}

/// Converts frames to one batch [N, 3, resolution, resolution] (0..255) for the encoders.
pub fn frames_to_batch(frames: &[Frame], resolution: usize, device: &Device) -> Result<Tensor> {
    if frames.is_empty() {
        bail!("cannot make a batch of zero frames")
    }
    let mut data = Vec::with_capacity(frames.len() * 3 * resolution * resolution);
    for (i, f) in frames.iter().enumerate() {
        data.extend(
            f.to_rgb_chw(resolution)
                .map_err(|e| e.context(format!("frame {i} of the batch")))?,
        );
    }
    Ok(Tensor::from_vec(
        data,
        (frames.len(), 3, resolution, resolution),
        device,
    )?)
}

/// For each output index along one axis: source indices and weights summing to 1.
fn axis_taps(src: usize, dst: usize, origin: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|o| {
            if scale >= 1.0 {
                // Box average over [o·s, (o+1)·s) with fractional end pixels.
                let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
                let mut taps = Vec::new();
                let mut i = a.floor() as usize;
                while (i as f64) < b && i < src {
                    let cover = (b.min(i as f64 + 1.0) - a.max(i as f64)).max(0.0);
                    if cover > 0.0 {
                        taps.push((origin + i, (cover / scale) as f32));
                    }
                    i += 1;
                }
                taps
            } else {
                // Bilinear at the output pixel centre (half-pixel convention).
                let c = ((o as f64 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f64);
                let i = c.floor() as usize;
                let f = (c - i as f64) as f32;
                if i + 1 < src && f > 0.0 {
                    vec![(origin + i, 1.0 - f), (origin + i + 1, f)]
                } else {
                    vec![(origin + i, 1.0)]
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pattern(w: u32, h: u32) -> Vec<[u8; 3]> {
        (0..w * h)
            .map(|i| [(i % 251) as u8, (i * 7 % 253) as u8, (i * 13 % 255) as u8])
            .collect()
    }

    #[test]
    fn every_encoding_with_padding_gives_the_same_rgb() -> Result<()> {
        let (w, h) = (37u32, 23u32);
        let px = pattern(w, h);
        let reference = Frame::packed(w, h, PixelEncoding::Rgb8, px.concat())?.to_rgb_chw(16)?;
        for enc in [
            PixelEncoding::Bgr8,
            PixelEncoding::Rgba8,
            PixelEncoding::Bgra8,
        ] {
            let step = w * enc.bytes_per_pixel() as u32 + 5; // padded rows
            let mut data = vec![0u8; (step * h) as usize];
            for y in 0..h as usize {
                for x in 0..w as usize {
                    let p = px[y * w as usize + x];
                    let q: Vec<u8> = match enc {
                        PixelEncoding::Bgr8 => vec![p[2], p[1], p[0]],
                        PixelEncoding::Rgba8 => vec![p[0], p[1], p[2], 255],
                        PixelEncoding::Bgra8 => vec![p[2], p[1], p[0], 9],
                        _ => unreachable!(),
                    };
                    let at = y * step as usize + x * q.len();
                    data[at..at + q.len()].copy_from_slice(&q);
                }
            }
            assert_eq!(
                Frame::new(w, h, step, enc, data)?.to_rgb_chw(16)?,
                reference,
                "{enc:?}"
            );
        }
        Ok(())
    }

    #[test]
    fn resize_preserves_constant_images_and_crops_centre() -> Result<()> {
        let data = vec![200u8; 64 * 48];
        let out = Frame::packed(64, 48, PixelEncoding::Mono8, data)?.to_rgb_chw(32)?;
        assert!(out.iter().all(|v| (v - 200.0).abs() < 1e-3));
        // The 8 left columns are black; the centre crop keeps columns 24..72, so no black remains.
        let mut img = vec![255u8; 96 * 48];
        for y in 0..48 {
            for x in 0..8 {
                img[y * 96 + x] = 0;
            }
        }
        let out = Frame::packed(96, 48, PixelEncoding::Mono8, img)?.to_rgb_chw(12)?;
        assert!(
            out.iter().all(|v| (v - 255.0).abs() < 1e-3),
            "the black band is cropped away"
        );
        let up =
            Frame::packed(2, 2, PixelEncoding::Mono8, vec![0u8, 100, 0, 100])?.to_rgb_chw(8)?;
        assert!(up[0] < up[7] && up.iter().all(|v| (0.0..=100.0).contains(v)));
        Ok(())
    }

    #[test]
    fn a_frame_at_model_size_is_copied_exactly() -> Result<()> {
        let (w, h) = (6u32, 4u32);
        let px = pattern(w, h);
        let out = Frame::packed(w, h, PixelEncoding::Rgb8, px.concat())?.to_rgb_chw(4)?;
        // Centre crop of 4 columns starts at x = 1.
        for y in 0..4usize {
            for x in 0..4usize {
                for c in 0..3 {
                    assert_eq!(out[c * 16 + y * 4 + x], px[y * 6 + x + 1][c] as f32);
                }
            }
        }
        Ok(())
    }

    #[test]
    fn batches_stack_frames() -> Result<()> {
        let a = Frame::packed(4, 4, PixelEncoding::Mono8, vec![10u8; 16])?;
        let b = Frame::packed(8, 6, PixelEncoding::Mono8, vec![20u8; 48])?;
        let t = frames_to_batch(&[a, b], 4, &Device::Cpu)?;
        assert_eq!(t.dims(), &[2, 3, 4, 4]);
        assert_eq!(t.get(1)?.flatten_all()?.to_vec1::<f32>()?[0], 20.0);
        assert!(frames_to_batch(&[], 4, &Device::Cpu).is_err());
        Ok(())
    }

    #[test]
    fn bad_frames_are_errors_naming_the_value() {
        let e = |r: Result<Frame>| r.unwrap_err().to_string();
        assert!(e(Frame::packed(0, 4, PixelEncoding::Rgb8, Vec::<u8>::new())).contains("0x4"));
        assert!(e(Frame::new(4, 4, 11, PixelEncoding::Rgb8, vec![0u8; 100])).contains("step 11"));
        assert!(e(Frame::packed(4, 4, PixelEncoding::Rgb8, vec![0u8; 47])).contains("47 bytes"));
        assert!(e(Frame::from_ros(4, 4, 12, "yuv422", &[0u8; 48])).contains("yuv422"));
        assert!(e(Frame::packed(
            100_000,
            1,
            PixelEncoding::Mono8,
            Vec::<u8>::new()
        ))
        .contains("100000"));
        let f = Frame::packed(2, 2, PixelEncoding::Mono8, vec![0u8; 4]).unwrap();
        assert!(f
            .to_rgb_chw(0)
            .unwrap_err()
            .to_string()
            .contains("resolution 0"));
    }
}
