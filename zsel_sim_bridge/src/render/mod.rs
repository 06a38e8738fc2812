//! The egocentric camera: a pinhole at eye height with no pitch (90° horizontal FoV, 1.25 m by
//! default) rendering RGB, depth (metres, along the optical axis) and a semantic buffer
//! (instance, class, room per pixel) into caller-provided buffers, with no allocation per
//! frame. Walls and furniture are vertical prisms, so the renderer casts one ray per image
//! column against the prisms projected for the frame ([`trace`]) and fills vertical spans
//! front to back ([`column`]).

mod accel;
mod column;
mod hit_rows;
mod lanes;
mod texture;
mod trace;
mod transpose;

use crate::scene::{Material, Pose, Scene, Shader, CLASS_WALL};
use accel::RoomGrid;
use texture::Texture;
use trace::{RenderPrism, TraceArea};

/// Semantic room id of pixels outside every room.
pub const NO_ROOM: u8 = 255;

/// What one pixel shows: object instance (0 for walls, floor, ceiling), semantic class
/// (`scene::CLASS_*` or `ObjectKind::class_code`) and room id ([`NO_ROOM`] if none).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SemanticPixel {
    /// Object instance id (`ObjectSpec::id`), 0 for structure.
    pub instance: u16,
    /// Semantic class code.
    pub class: u8,
    /// Room id.
    pub room: u8,
}

impl SemanticPixel {
    /// The pixel's in-memory bytes (`repr(C)`: instance, class, room) as a little-endian
    /// word, for kernels that store pixels as words.
    #[inline(always)]
    pub(crate) fn to_bits(self) -> u32 {
        self.instance as u32 | (self.class as u32) << 16 | (self.room as u32) << 24
    }

    /// The goal category shown, if the pixel is an object of one.
    pub fn category(&self) -> Option<zsel_msgs::vocab::ObjectCategory> {
        crate::scene::ObjectKind::from_class_code(self.class).and_then(|k| k.category())
    }
}

/// Intrinsics of the egocentric camera.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraConfig {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Horizontal field of view, degrees (square pixels fix the vertical one).
    pub hfov_deg: f32,
    /// Height of the optical centre above the floor, metres.
    pub eye_height: f32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            width: 128,
            height: 128,
            hfov_deg: 90.0,
            eye_height: 1.25,
        }
    }
}

impl CameraConfig {
    /// The default camera (90°, 1.25 m) at another resolution.
    pub fn with_size(width: usize, height: usize) -> CameraConfig {
        CameraConfig {
            width,
            height,
            ..CameraConfig::default()
        }
    }
}

/// Why a frame could not be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The camera settings are unusable.
    #[error("camera: {0}")]
    Camera(String),
    /// An output buffer has the wrong length.
    #[error("{buffer} buffer has {got} elements, the {width}x{height} camera needs {want}")]
    BufferSize {
        buffer: &'static str,
        got: usize,
        want: usize,
        width: usize,
        height: usize,
    },
    /// The pose is not finite or lies absurdly far from the house.
    #[error("pose {0:?} must be finite and within 10 km of the origin")]
    Pose(Pose),
}

/// Largest |x|, |y| a rendered pose may have (keeps all texture coordinates in i32 range).
pub(crate) const MAX_POSE_COORD: f32 = 1e4;

/// A camera with its per-row and per-column ray tables precomputed.
#[derive(Clone, Debug)]
pub struct Camera {
    config: CameraConfig,
    /// Horizontal image-plane coordinate of each column (at unit forward distance).
    col_u: Vec<f32>,
    /// Vertical image-plane coordinate of each row (positive up).
    row_v: Vec<f32>,
    /// 1 / row_v (infinite for a row exactly on the horizon).
    inv_v: Vec<f32>,
    tan_v: f32,
    /// Tangent of half the horizontal FoV.
    tan_h: f32,
}

/// Largest supported image height (the per-column coverage mask is fixed-size).
pub const MAX_HEIGHT: usize = 2048;

impl Camera {
    /// Precomputes the ray tables; errors on zero or oversized images and odd FoVs.
    pub fn new(config: CameraConfig) -> Result<Camera, RenderError> {
        if config.width == 0
            || config.height == 0
            || config.height > MAX_HEIGHT
            || config.width > 8192
        {
            return Err(RenderError::Camera(format!(
                "size {}x{} must be 1..=8192 x 1..={MAX_HEIGHT}",
                config.width, config.height
            )));
        }
        if !(config.hfov_deg > 1.0 && config.hfov_deg < 179.0) {
            return Err(RenderError::Camera(format!(
                "hfov_deg {} must be in (1, 179)",
                config.hfov_deg
            )));
        }
        if !(config.eye_height.is_finite() && config.eye_height > 0.0) {
            return Err(RenderError::Camera(format!(
                "eye_height {} must be positive",
                config.eye_height
            )));
        }
        let tan_h = (config.hfov_deg.to_radians() * 0.5).tan();
        let tan_v = tan_h * config.height as f32 / config.width as f32;
        let (w, h) = (config.width as f32, config.height as f32);
        let col_u = (0..config.width)
            .map(|c| (2.0 * (c as f32 + 0.5) / w - 1.0) * tan_h)
            .collect();
        let row_v: Vec<f32> = (0..config.height)
            .map(|r| (1.0 - 2.0 * (r as f32 + 0.5) / h) * tan_v)
            .collect();
        let inv_v = row_v.iter().map(|&v| 1.0 / v).collect();
        Ok(Camera {
            config,
            col_u,
            row_v,
            inv_v,
            tan_v,
            tan_h,
        })
    }

    /// The settings.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// Image width.
    pub fn width(&self) -> usize {
        self.config.width
    }

    /// Image height.
    pub fn height(&self) -> usize {
        self.config.height
    }

    /// Pixels per frame.
    pub fn pixels(&self) -> usize {
        self.config.width * self.config.height
    }
}

/// Output buffers of one frame, row-major from the top-left: RGB (3 bytes a pixel), and
/// optionally depth (metres) and semantics. They may be slices of a larger batch buffer.
pub struct FrameMut<'a> {
    /// `width * height * 3` bytes, RGB.
    pub rgb: &'a mut [u8],
    /// `width * height` depths in metres along the optical axis.
    pub depth: Option<&'a mut [f32]>,
    /// `width * height` semantic pixels.
    pub semantic: Option<&'a mut [SemanticPixel]>,
}

/// An owned frame (convenience for tools, tests and exports).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// RGB bytes, row-major.
    pub rgb: Vec<u8>,
    /// Depth in metres, row-major.
    pub depth: Vec<f32>,
    /// Semantic pixels, row-major.
    pub semantic: Vec<SemanticPixel>,
}

impl Frame {
    /// A black frame of this size.
    pub fn new(width: usize, height: usize) -> Frame {
        let n = width * height;
        Frame {
            width,
            height,
            rgb: vec![0; n * 3],
            depth: vec![0.0; n],
            semantic: vec![SemanticPixel::default(); n],
        }
    }

    /// Borrows all three buffers for rendering into.
    pub fn as_mut(&mut self) -> FrameMut<'_> {
        FrameMut {
            rgb: &mut self.rgb,
            depth: Some(&mut self.depth),
            semantic: Some(&mut self.semantic),
        }
    }

    /// Fraction of pixels showing this object instance.
    pub fn instance_fraction(&self, instance: u16) -> f32 {
        self.semantic
            .iter()
            .filter(|s| s.instance == instance)
            .count() as f32
            / self.semantic.len().max(1) as f32
    }
}

/// A scene prepared for rendering: prisms, materials and acceleration grids. Immutable and
/// `Sync`, so one renderer serves every thread.
#[derive(Clone, Debug)]
pub struct Renderer {
    prisms: Vec<RenderPrism>,
    materials: Vec<Shader>,
    area: TraceArea,
    rooms: RoomGrid,
    room_wall: Vec<Shader>,
    floor_tex: Vec<Texture>,
    /// Floor look of pixels outside every room.
    floor_fallback: Texture,
    wall_tex: Vec<Texture>,
    room_rects: Vec<crate::scene::Rect>,
    ceiling: Shader,
    ceiling_height: f32,
}

/// Material index meaning "the wall material of the room on the viewed side".
const ROOM_WALL: u16 = u16::MAX;

impl Renderer {
    /// Prepares a scene for rendering.
    pub fn new(scene: &Scene) -> Renderer {
        let ceiling_height = scene.ceiling_height();
        let mut materials: Vec<Material> = Vec::new();
        let intern = |m: Material, materials: &mut Vec<Material>| -> u16 {
            if let Some(i) = materials.iter().position(|x| *x == m) {
                i as u16
            } else {
                materials.push(m);
                (materials.len() - 1) as u16
            }
        };
        let mut prisms = Vec::new();
        for w in scene.walls() {
            let material = match w.material {
                Some(m) => intern(m, &mut materials),
                None => ROOM_WALL,
            };
            let terminator = w.z_min <= 1e-3 && w.z_max >= ceiling_height - 1e-3;
            prisms.push(RenderPrism::new(
                w.footprint,
                w.z_min,
                w.z_max,
                material,
                0,
                CLASS_WALL,
                NO_ROOM,
                terminator,
            ));
        }
        for op in scene.object_parts() {
            let o = &scene.objects()[op.object];
            let material = intern(op.part.material, &mut materials);
            prisms.push(RenderPrism::new(
                op.part.footprint,
                op.part.z_min,
                op.part.z_max,
                material,
                o.id,
                o.kind.class_code(),
                o.room,
                false,
            ));
        }
        let area = TraceArea::new(scene.bounds());
        let rooms = RoomGrid::build(scene);
        Renderer {
            prisms,
            materials: materials.iter().map(Material::shader).collect(),
            area,
            rooms,
            room_wall: scene.rooms().iter().map(|r| r.wall.shader()).collect(),
            room_rects: scene.rooms().iter().map(|r| r.rect).collect(),
            floor_tex: scene
                .rooms()
                .iter()
                .map(|r| Texture::floor(&r.floor.shader()))
                .collect(),
            floor_fallback: Texture::solid(0x0080_8080),
            wall_tex: scene
                .rooms()
                .iter()
                .map(|r| Texture::wall(&r.wall.shader(), ceiling_height))
                .collect(),
            ceiling: scene.spec().ceiling.shader(),
            ceiling_height,
        }
    }

    fn check(camera: &Camera, out: &FrameMut<'_>) -> Result<(), RenderError> {
        let n = camera.pixels();
        let (width, height) = (camera.width(), camera.height());
        if out.rgb.len() != n * 3 {
            return Err(RenderError::BufferSize {
                buffer: "rgb",
                got: out.rgb.len(),
                want: n * 3,
                width,
                height,
            });
        }
        if let Some(d) = &out.depth {
            if d.len() != n {
                return Err(RenderError::BufferSize {
                    buffer: "depth",
                    got: d.len(),
                    want: n,
                    width,
                    height,
                });
            }
        }
        if let Some(s) = &out.semantic {
            if s.len() != n {
                return Err(RenderError::BufferSize {
                    buffer: "semantic",
                    got: s.len(),
                    want: n,
                    width,
                    height,
                });
            }
        }
        Ok(())
    }

    /// Renders the view from `pose` into `out` (RGB always; depth and semantics if given).
    pub fn render(
        &self,
        camera: &Camera,
        pose: &Pose,
        out: FrameMut<'_>,
    ) -> Result<(), RenderError> {
        Renderer::check(camera, &out)?;
        let finite = pose.position.is_finite() && pose.heading.is_finite();
        if !finite || pose.position.abs().max_element() > MAX_POSE_COORD {
            return Err(RenderError::Pose(*pose));
        }
        match (out.depth, out.semantic) {
            (Some(d), Some(s)) => {
                column::render_columns::<true, true>(self, camera, pose, out.rgb, d, s)
            }
            (Some(d), None) => {
                column::render_columns::<true, false>(self, camera, pose, out.rgb, d, &mut [])
            }
            (None, Some(s)) => {
                column::render_columns::<false, true>(self, camera, pose, out.rgb, &mut [], s)
            }
            (None, None) => column::render_columns::<false, false>(
                self,
                camera,
                pose,
                out.rgb,
                &mut [],
                &mut [],
            ),
        }
        Ok(())
    }

    /// Renders RGB only (the trainer's common case; skips depth and semantic writes).
    pub fn render_rgb_only(
        &self,
        camera: &Camera,
        pose: &Pose,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        self.render(
            camera,
            pose,
            FrameMut {
                rgb,
                depth: None,
                semantic: None,
            },
        )
    }

    /// Renders a new owned frame with all three buffers.
    pub fn render_frame(&self, camera: &Camera, pose: &Pose) -> Frame {
        let mut f = Frame::new(camera.width(), camera.height());
        self.render(camera, pose, f.as_mut())
            .expect("frame buffers match the camera");
        f
    }
}

#[cfg(test)]
mod tests;
