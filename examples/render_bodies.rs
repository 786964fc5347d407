//! Renders posed bodies of a model to a PNG, to look at: one row per named pose, one column per
//! preset (children to elders), all at the same scale on a common floor, seen from the front
//! (the body's left on the image's right), plus a side view of the walking row.
//!
//! `cargo run --release --example render_bodies -- [MODEL.npz] [OUT.png]`
//! (defaults: models/body/open-body.npz, target/renders/bodies.png)

use std::path::PathBuf;

use glam::DVec3;
use image::{Rgb, RgbImage};
use mocap::body::{BodyModel, BodyParams, Vertices, named_pose};

const CELL_W: u32 = 220;
const CELL_H: u32 = 300;
/// Pixels per metre, shared by every cell so sizes compare.
const PX_PER_M: f64 = 140.0;

/// A z-buffered, flat-shaded orthographic rasteriser. `view` maps a world point to
/// (pixel x, pixel y, depth towards the viewer).
/// `light` points from the body towards the light, in world coordinates.
fn draw(
    image: &mut RgbImage,
    depth: &mut [f64],
    vertices: &[DVec3],
    faces: &[[u32; 3]],
    colour: [f64; 3],
    light: DVec3,
    view: impl Fn(DVec3) -> DVec3,
) {
    let (w, h) = image.dimensions();
    let screen: Vec<DVec3> = vertices.iter().map(|&v| view(v)).collect();
    for f in faces {
        let [a, b, c] = f.map(|i| screen[i as usize]);
        // Screen y grows downwards, so a counter-clockwise (outward) triangle has negative area.
        let area = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
        if area >= 0.0 {
            continue;
        }
        let [wa, wb, wc] = f.map(|i| vertices[i as usize]);
        let normal = (wb - wa).cross(wc - wa).normalize_or_zero();
        let shade = 0.25 + 0.75 * normal.dot(light).max(0.0);
        let rgb = Rgb(colour.map(|c| (255.0 * c * shade).clamp(0.0, 255.0) as u8));
        let (x0, x1) = (
            a.x.min(b.x).min(c.x).floor().max(0.0) as u32,
            a.x.max(b.x).max(c.x).ceil().min(w as f64 - 1.0) as u32,
        );
        let (y0, y1) = (
            a.y.min(b.y).min(c.y).floor().max(0.0) as u32,
            a.y.max(b.y).max(c.y).ceil().min(h as f64 - 1.0) as u32,
        );
        for py in y0..=y1 {
            for px in x0..=x1 {
                let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
                let l0 = ((b.x - x) * (c.y - y) - (c.x - x) * (b.y - y)) / area;
                let l1 = ((c.x - x) * (a.y - y) - (a.x - x) * (c.y - y)) / area;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = l0 * a.z + l1 * b.z + l2 * c.z;
                let slot = &mut depth[(py * w + px) as usize];
                if z > *slot {
                    *slot = z;
                    image.put_pixel(px, py, rgb);
                }
            }
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let model_path = args.next().map(PathBuf::from).unwrap_or_else(|| "models/body/open-body.npz".into());
    let out = args.next().map(PathBuf::from).unwrap_or_else(|| "target/renders/bodies.png".into());
    let model = BodyModel::load(&model_path)?;
    let wanted = ["infant_1y", "girl_6y", "boy_14y", "adult_female", "adult_male", "elder_male"];
    let presets: Vec<_> = wanted.iter().filter_map(|n| model.preset(n)).collect();
    let shapes: Vec<(String, Vec<f64>)> = if presets.is_empty() {
        vec![("mean".into(), vec![0.0; model.num_betas()])]
    } else {
        presets.iter().map(|p| (p.name.clone(), p.betas.clone())).collect()
    };
    let poses = ["tpose", "walk", "sit", "arms_up"];
    let (w, h) = (CELL_W * shapes.len() as u32, CELL_H * (poses.len() as u32 + 1));
    let mut image = RgbImage::from_pixel(w, h, Rgb([245, 245, 240]));
    let mut depth = vec![f64::NEG_INFINITY; (w * h) as usize];
    let palette = [
        [0.9, 0.5, 0.3],
        [0.4, 0.7, 0.4],
        [0.3, 0.6, 0.9],
        [0.8, 0.4, 0.7],
        [0.5, 0.5, 0.9],
        [0.7, 0.7, 0.4],
    ];

    for (row, pose_name) in poses.iter().chain(std::iter::once(&"walk")).enumerate() {
        let side = row == poses.len();
        let pose = named_pose(pose_name).expect("a known pose");
        for (col, (_, betas)) in shapes.iter().enumerate() {
            let params = BodyParams { betas, pose: &pose, scale: 1.0, transl: DVec3::ZERO };
            let posed = model.forward(&params, Vertices::All);
            let floor = posed.vertices.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
            let centre = posed.vertices.iter().map(|v| if side { v.z } else { v.x }).sum::<f64>()
                / posed.vertices.len() as f64;
            let origin =
                (f64::from(col as u32 * CELL_W + CELL_W / 2), f64::from((row as u32 + 1) * CELL_H - 12));
            // Front: looking along −z at a body facing +z, so +x is to the right. Side: looking
            // along −x, so +z (the body's front) is to the left.
            let view = |v: DVec3| {
                let (across, towards) = if side { (-(v.z - centre), v.x) } else { (v.x - centre, v.z) };
                DVec3::new(origin.0 + across * PX_PER_M, origin.1 - (v.y - floor) * PX_PER_M, towards)
            };
            let light = if side { DVec3::new(1.0, 0.6, 0.4) } else { DVec3::new(0.4, 0.6, 1.0) }.normalize();
            draw(
                &mut image,
                &mut depth,
                &posed.vertices,
                &model.faces,
                palette[col % palette.len()],
                light,
                view,
            );
        }
    }
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    image.save(&out)?;
    println!(
        "wrote {} ({} shapes: {})",
        out.display(),
        shapes.len(),
        shapes.iter().map(|s| s.0.as_str()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}
