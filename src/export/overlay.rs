//! `overlay.mp4`: the fitted bodies drawn over the original video, to see at a glance whether the
//! capture follows the people.
//!
//! Each frame of the video the result covers (`CaptureResult::source_frames`) is decoded, every
//! person in it is posed (the body model's full mesh at their fitted β, scale and pose, in the
//! camera frame, so it projects through the result's intrinsics straight onto the image) and
//! rasterised with a z-buffer; the visible surface is shaded by a light at the camera and blended
//! over the picture at 60 % in the person's colour (`export::palette`) with a solid outline, their
//! id above the head. A 1 m grid on the floor (when there is one) is drawn under the people.
//! Same size (an odd side gets one black row or column, as H.264 needs even sizes) and the
//! result's frame rate; H.264 through FFmpeg's libraries (`video::Encoder`).

use std::path::Path;

use ab_glyph::FontRef;
use glam::DVec3;
use image::{Rgb, RgbImage};

use super::world::WorldFrame;
use super::{CaptureResult, ExportError, palette};
use crate::body::{BodyModel, BodyParams, Vertices};
use crate::render::raster::{Mesh, NO_LABEL, Raster};
use crate::video::{DecodeOptions, Decoder, Encoder, FrameRange, Intrinsics, VideoError, probe};

/// How much of a person's colour covers the video where their body is.
const BODY_OPACITY: f32 = 0.6;
const GRID_OPACITY: f32 = 0.3;
const GRID_STEP_M: f64 = 1.0;
const LABEL_PX: f32 = 18.0;

/// Why a video cannot carry the overlay of a result, found before anything is written.
pub fn check_video(result: &CaptureResult, video: &Path) -> Result<(), ExportError> {
    let info = probe(video).map_err(|source| ExportError::Video { source })?;
    let mismatch = |why: String| Err(ExportError::VideoMismatch { video: video.to_owned(), why });
    if let Some([w, h]) = result.image_size
        && (w, h) != (info.width, info.height)
    {
        return mismatch(format!("it is {}x{}, the result was made from {w}x{h}", info.width, info.height));
    }
    let frames = result.frames.len();
    let needed = last_video_frame(result).map_or(0, |f| f + 1);
    if info.frame_count < needed as u64 {
        return mismatch(format!("it has {} frames, the result's {frames} need {needed}", info.frame_count));
    }
    let stride = result.source_frames.map_or(1, |s| s.stride) as f64;
    if (info.fps / stride - result.fps).abs() > 1e-3 * result.fps {
        return mismatch(format!(
            "it runs at {:.3} fps, the result at {:.3} (every {stride} frames)",
            info.fps, result.fps
        ));
    }
    Ok(())
}

/// The video frame of the result's last frame.
fn last_video_frame(result: &CaptureResult) -> Option<usize> {
    let (start, stride) = result.source_frames.map_or((0, 1), |s| (s.start, s.stride));
    result.frames.len().checked_sub(1).map(|t| start + t * stride)
}

/// Writes the overlay of `result` (made with `model`) on `video` to `path` (an .mp4, written in
/// place: the caller stages it).
pub fn write_overlay(
    path: &Path,
    result: &CaptureResult,
    model: &BodyModel,
    video: &Path,
) -> Result<(), ExportError> {
    check_video(result, video)?;
    let video_error = |source: VideoError| ExportError::Video { source };
    let Some(last) = last_video_frame(result) else {
        return Err(ExportError::VideoMismatch {
            video: video.to_owned(),
            why: "the result has no frames".into(),
        });
    };
    let (start, stride) = result.source_frames.map_or((0, 1), |s| (s.start, s.stride));
    let options =
        DecodeOptions { range: FrameRange { start, end: Some(last + 1) }, stride, ..DecodeOptions::new() };
    let decoder = Decoder::open(video, options).map_err(video_error)?;
    let (width, height) = decoder.output_size();
    let mut encoder =
        Encoder::create(path, width + width % 2, height + height % 2, result.fps).map_err(video_error)?;
    let painter = Painter::new(result, model, width, height);
    for (t, frame) in decoder.enumerate() {
        let frame = frame.map_err(video_error)?;
        if t >= result.frames.len() {
            break;
        }
        let mut image = frame.image;
        painter.paint(&mut image, t);
        let image = match (width % 2, height % 2) {
            (0, 0) => image,
            _ => {
                let mut even = RgbImage::new(width + width % 2, height + height % 2);
                image::imageops::replace(&mut even, &image, 0, 0);
                even
            }
        };
        encoder.push(&image).map_err(video_error)?;
    }
    encoder.finish().map_err(video_error)?;
    Ok(())
}

/// What draws one frame: the people, the floor grid, the labels.
pub struct Painter<'a> {
    result: &'a CaptureResult,
    model: &'a BodyModel,
    camera: Intrinsics,
    width: u32,
    height: u32,
    /// Camera-frame points along the floor grid's lines, about a centimetre apart.
    grid: Vec<DVec3>,
    /// Up in the camera frame (the floor's normal, else the image's up).
    up: DVec3,
    font: FontRef<'static>,
}

impl<'a> Painter<'a> {
    pub fn new(result: &'a CaptureResult, model: &'a BodyModel, width: u32, height: u32) -> Self {
        let world = WorldFrame::new(result.floor.as_ref());
        let grid = match result.floor {
            Some(_) => floor_grid(result, &world),
            None => Vec::new(),
        };
        let up = result.floor.map_or(DVec3::NEG_Y, |f| DVec3::from_array(f.normal));
        let font =
            FontRef::try_from_slice(super::topview::FONT).expect("the compiled-in font is valid TrueType");
        Self { result, model, camera: result.intrinsics, width, height, grid, up, font }
    }

    /// Draws result frame `t` over `image` (the video frame, the result's size).
    pub fn paint(&self, image: &mut RgbImage, t: usize) {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut posed = Vec::new();
        for person in &self.result.people {
            let Ok(i) = person.frames.binary_search(&t) else { continue };
            let params = BodyParams {
                betas: &person.betas,
                pose: &person.pose[i],
                scale: person.scale,
                transl: DVec3::from_array(person.transl[i]),
            };
            posed.push((
                person.id,
                self.model.forward(&params, Vertices::All).vertices,
                person.joints[i][15],
            ));
        }
        let meshes: Vec<Mesh<'_>> = posed
            .iter()
            .enumerate()
            .map(|(n, (_, vertices, _))| Mesh { vertices, faces: &self.model.faces, label: n as u16 + 1 })
            .collect();
        let mut raster = Raster::new(w, h);
        raster.draw(&self.camera, &meshes);

        // The floor grid first, hidden where a body is in front of it.
        let k = &self.camera;
        for p in &self.grid {
            let (u, v) = (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
            if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
                continue;
            }
            let (x, y) = (u as usize, v as usize);
            if raster.depth[y * w + x] > p.z {
                blend(image.get_pixel_mut(x as u32, y as u32), [255, 255, 255], GRID_OPACITY);
            }
        }

        let normals: Vec<Vec<DVec3>> = posed
            .iter()
            .map(|(_, v, _)| {
                self.model
                    .faces
                    .iter()
                    .map(|f| {
                        let [a, b, c] = f.map(|i| v[i as usize]);
                        (b - a).cross(c - a).normalize_or_zero()
                    })
                    .collect()
            })
            .collect();
        for y in 0..h {
            for x in 0..w {
                let label = raster.label[y * w + x];
                if label == NO_LABEL {
                    continue;
                }
                let n = label as usize - 1;
                let color = palette::person_color(posed[n].0);
                let edge = (x + 1 < w && raster.label[y * w + x + 1] != label)
                    || (y + 1 < h && raster.label[(y + 1) * w + x] != label)
                    || (x > 0 && raster.label[y * w + x - 1] != label)
                    || (y > 0 && raster.label[(y - 1) * w + x] != label);
                let pixel = image.get_pixel_mut(x as u32, y as u32);
                if edge {
                    *pixel = Rgb(color.map(|c| (c as f32 * 0.7) as u8));
                    continue;
                }
                let ray = DVec3::new((x as f64 + 0.5 - k.cx) / k.fx, (y as f64 + 0.5 - k.cy) / k.fy, 1.0)
                    .normalize();
                let normal = normals[n][raster.triangle[y * w + x] as usize];
                let shade = 0.35 + 0.65 * normal.dot(ray).abs();
                blend(pixel, color.map(|c| (c as f64 * shade).min(255.0) as u8), BODY_OPACITY);
            }
        }

        // Each person's id above their head.
        for (id, _, head) in &posed {
            let top = DVec3::from_array(*head) + self.up * 0.3;
            if top.z <= crate::render::raster::NEAR_M {
                continue;
            }
            let (u, v) = (k.fx * top.x / top.z + k.cx, k.fy * top.y / top.z + k.cy);
            let text = id.to_string();
            let (x, y) = (u as i32 - (LABEL_PX * 0.3 * text.len() as f32) as i32, v as i32 - LABEL_PX as i32);
            let color = Rgb(palette::person_color(*id));
            imageproc::drawing::draw_text_mut(
                image,
                Rgb([0, 0, 0]),
                x + 1,
                y + 1,
                LABEL_PX,
                &self.font,
                &text,
            );
            imageproc::drawing::draw_text_mut(image, color, x, y, LABEL_PX, &self.font, &text);
        }
    }
}

fn blend(pixel: &mut Rgb<u8>, color: [u8; 3], opacity: f32) {
    for (p, c) in pixel.0.iter_mut().zip(color) {
        *p = (*p as f32 * (1.0 - opacity) + c as f32 * opacity).round() as u8;
    }
}

/// Points along the floor's 1 m grid lines under the people (their paths' extent and 2 m
/// around), in the camera frame, about a centimetre apart.
fn floor_grid(result: &CaptureResult, world: &WorldFrame) -> Vec<DVec3> {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for j in result.people.iter().flat_map(|p| p.joints.iter()) {
        let p = world.point(DVec3::from_array(j[0]));
        lo = lo.min(p);
        hi = hi.max(p);
    }
    if !lo.is_finite() {
        return Vec::new();
    }
    let (x0, x1) = (((lo.x - 2.0) / GRID_STEP_M).floor(), ((hi.x + 2.0) / GRID_STEP_M).ceil());
    let (z0, z1) = (((lo.z - 2.0) / GRID_STEP_M).floor(), ((hi.z + 2.0) / GRID_STEP_M).ceil());
    let to_camera = world.rotation.transpose();
    let mut points = Vec::new();
    let samples = |a: f64, b: f64| {
        let n = ((b - a) * GRID_STEP_M / 0.01).ceil() as usize;
        (0..=n).map(move |i| a * GRID_STEP_M + (b - a) * GRID_STEP_M * i as f64 / n as f64)
    };
    for line in (x0 as i64)..=(x1 as i64) {
        let x = line as f64 * GRID_STEP_M;
        points.extend(samples(z0, z1).map(|z| DVec3::new(x, 0.0, z)));
    }
    for line in (z0 as i64)..=(z1 as i64) {
        let z = line as f64 * GRID_STEP_M;
        points.extend(samples(x0, x1).map(|x| DVec3::new(x, 0.0, z)));
    }
    points
        .into_iter()
        .map(|p| to_camera * p + world.origin)
        .filter(|p| p.z > crate::render::raster::NEAR_M)
        .collect()
}
