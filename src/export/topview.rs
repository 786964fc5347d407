//! `topview.png`: everyone's path on the floor seen from above, in metres, drawn with plotters.
//!
//! The world frame of every export (`export::world`) seen from above: x to the right, the camera's
//! forward direction on the floor up the page, the camera at (0, 0) with the outline of the floor
//! it sees.
//! Each person's pelvis traces a line in their colour (`export::palette`) from a hollow circle
//! where they first appear to a filled one where they last are, labelled with their id and
//! height. Both axes have the same metres per pixel, and a scale bar gives the size at a glance.

use std::path::Path;
use std::sync::Once;

use glam::DVec3;
use plotters::prelude::*;

use super::world::WorldFrame;
use super::{CaptureResult, ExportError, palette};
use crate::body::BodyModel;

/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1200, 900);
const MARGIN: u32 = 20;
const CAPTION_PX: u32 = 28;
const X_LABELS_PX: u32 = 45;
const Y_LABELS_PX: u32 = 60;

/// The labels' font, compiled in (assets/fonts) so the figure needs no system fonts.
pub(crate) static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is a valid TrueType file compiled into the binary; registering cannot fail.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Where things are on the page: the floor rectangle the plot shows, in metres (x, forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub x: (f64, f64),
    pub forward: (f64, f64),
}

impl Layout {
    /// The floor area holding the camera and every path with half a metre around, widened on one
    /// axis so that a metre is as long across as up.
    pub fn of(result: &CaptureResult) -> Self {
        let world = WorldFrame::new(result.floor.as_ref());
        let mut lo = (-1.0f64, -0.5f64);
        let mut hi = (1.0f64, 1.0f64);
        for p in result.people.iter().flat_map(|p| p.joints.iter()) {
            let (x, f) = on_floor(world.point(DVec3::from_array(p[0])));
            lo = (lo.0.min(x), lo.1.min(f));
            hi = (hi.0.max(x), hi.1.max(f));
        }
        let (mut x, mut forward) = ((lo.0 - 0.5, hi.0 + 0.5), (lo.1 - 0.5, hi.1 + 0.5));
        let (pw, ph) = plot_pixels();
        let per_px = ((x.1 - x.0) / pw).max((forward.1 - forward.0) / ph);
        let grow = |(a, b): (f64, f64), px: f64| {
            let extra = (per_px * px - (b - a)) / 2.0;
            (a - extra, b + extra)
        };
        x = grow(x, pw);
        forward = grow(forward, ph);
        Self { x, forward }
    }

    /// The pixel of a floor point (x, forward) in the figure.
    pub fn pixel(&self, x: f64, forward: f64) -> (f64, f64) {
        let (pw, ph) = plot_pixels();
        let left = (MARGIN + Y_LABELS_PX) as f64;
        let top = (MARGIN + CAPTION_PX) as f64;
        (
            left + (x - self.x.0) / (self.x.1 - self.x.0) * pw,
            top + (self.forward.1 - forward) / (self.forward.1 - self.forward.0) * ph,
        )
    }
}

/// The plot's inner size in pixels (the figure less the margins, caption and axis labels).
fn plot_pixels() -> (f64, f64) {
    ((SIZE.0 - 2 * MARGIN - Y_LABELS_PX) as f64, (SIZE.1 - 2 * MARGIN - CAPTION_PX - X_LABELS_PX) as f64)
}

/// A world point on the floor plot: (x, forward = −z).
fn on_floor(p: DVec3) -> (f64, f64) {
    (p.x, -p.z)
}

/// Writes the figure to `path` (PNG), atomically.
pub fn write_topview(path: &Path, result: &CaptureResult, model: &BodyModel) -> Result<(), ExportError> {
    let image = topview_image(result, model).map_err(|e| ExportError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(format!("cannot draw the top view: {e}")),
    })?;
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| ExportError::Write { path: path.to_owned(), source: std::io::Error::other(e) })?;
    crate::atomic::write(path, &png).map_err(|source| ExportError::Write { path: path.to_owned(), source })
}

/// The figure as an image.
pub fn topview_image(result: &CaptureResult, model: &BodyModel) -> Result<image::RgbImage, String> {
    register_font();
    let world = WorldFrame::new(result.floor.as_ref());
    let layout = Layout::of(result);
    let mut pixels = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        let camera_height = world.camera_position().y;
        let caption = match world.on_floor {
            true => format!(
                "top view: {} people, the camera {camera_height:.2} m above the floor",
                result.people.len()
            ),
            false => {
                format!("top view: {} people (no floor found: the camera frame upright)", result.people.len())
            }
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 20))
            .margin(MARGIN)
            .x_label_area_size(X_LABELS_PX)
            .y_label_area_size(Y_LABELS_PX)
            .build_cartesian_2d(layout.x.0..layout.x.1, layout.forward.0..layout.forward.1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("forward (m)")
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;

        // The camera and the part of the floor it sees: the rays through the image's corners met
        // with the floor (those above the horizon drawn out to the plot's edge).
        let k = &result.intrinsics;
        let [width, height] =
            result.image_size.map_or([2.0 * k.cx, 2.0 * k.cy], |[w, h]| [w as f64, h as f64]);
        let reach = (layout.x.1 - layout.x.0).max(layout.forward.1 - layout.forward.0) * 2.0;
        let camera = world.camera_position();
        let mut footprint: Vec<(f64, f64)> = [(0.0, height), (width, height), (width, 0.0), (0.0, 0.0)]
            .iter()
            .map(|&(u, v)| {
                let ray =
                    (world.rotation * DVec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0)).normalize();
                let on_ground = camera.y / -ray.y;
                match ray.y < -1e-6 && on_ground < reach {
                    true => on_floor(camera + ray * on_ground),
                    false => on_floor(camera + DVec3::new(ray.x, 0.0, ray.z).normalize_or_zero() * reach),
                }
            })
            .collect();
        footprint.push(footprint[0]);
        let view = RGBColor(150, 150, 150).stroke_width(1);
        chart.draw_series(LineSeries::new(footprint, view)).map_err(e)?;
        chart.draw_series(std::iter::once(TriangleMarker::new((0.0, 0.0), 9, BLACK.filled()))).map_err(e)?;
        chart
            .draw_series(std::iter::once(Text::new("camera", (0.0, 0.0), ("sans-serif", 14).into_font())))
            .map_err(e)?;

        for person in &result.people {
            let [r, g, b] = palette::person_color(person.id);
            let color = RGBColor(r, g, b);
            let path: Vec<(f64, f64)> =
                person.joints.iter().map(|j| on_floor(world.point(DVec3::from_array(j[0])))).collect();
            let (Some(&start), Some(&end)) = (path.first(), path.last()) else { continue };
            chart.draw_series(LineSeries::new(path, color.stroke_width(3))).map_err(e)?;
            chart.draw_series(std::iter::once(Circle::new(start, 6, color.stroke_width(2)))).map_err(e)?;
            chart.draw_series(std::iter::once(Circle::new(end, 6, color.filled()))).map_err(e)?;
            let height = person.scale * model.height_m(&person.betas);
            let label = format!(" {}: {height:.2} m", person.id);
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    end,
                    ("sans-serif", 16).into_font().color(&color),
                )))
                .map_err(e)?;
        }

        // The scale bar, bottom left, a round length near a fifth of the width.
        let span = layout.x.1 - layout.x.0;
        let bar =
            [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0].into_iter().rfind(|&b| b <= span / 5.0).unwrap_or(0.5);
        let x0 = layout.x.0 + span * 0.04;
        let y0 = layout.forward.0 + (layout.forward.1 - layout.forward.0) * 0.04;
        chart
            .draw_series(LineSeries::new(vec![(x0, y0), (x0 + bar, y0)], BLACK.stroke_width(4)))
            .map_err(e)?;
        let text = format!("{bar} m");
        let above = y0 + (layout.forward.1 - layout.forward.0) * 0.035;
        chart
            .draw_series(std::iter::once(Text::new(text, (x0, above), ("sans-serif", 16).into_font())))
            .map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(image::RgbImage::from_raw(SIZE.0, SIZE.1, pixels).expect("the buffer has the figure's size"))
}
