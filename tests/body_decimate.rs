//! The decimated render mesh of the open body (`mocap::body::decimate`): a clean mesh of about
//! 1 600 vertices, whose posed subset renders the same silhouette and depth as the full model at
//! the fit's working resolution and at twice that, over the named poses, three views and three
//! shapes. `cargo test --release --test body_decimate -- --ignored --nocapture` prints the sizes
//! at several cell sizes and the LBS time saved.

use std::collections::HashSet;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;
use std::time::{Duration, Instant};

use glam::{DMat3, DVec3};
use mocap::body::rotation::axis_angle;
use mocap::body::{
    BodyModel, BodyParams, DEFAULT_CELL_M, POSE_NAMES, RenderMesh, Vertices, decimate, decimate_to,
    named_pose,
};
use mocap::render::raster::{Mesh, NO_LABEL, Raster};
use mocap::video::Intrinsics;

fn open_body() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

#[test]
fn the_default_mesh_of_the_open_body_is_clean_and_near_1500_vertices() {
    let model = open_body();
    let mesh = decimate(&model, DEFAULT_CELL_M);
    let (v, f) = (mesh.vertices.len(), mesh.faces.len());
    assert!((1400..=1800).contains(&v), "{v} vertices");
    // A closed surface of genus 0 has F = 2V − 4; clustering adds a few fins and leaves a few gaps.
    assert!((18 * v / 10..=23 * v / 10).contains(&f), "{f} faces for {v} vertices: not a closed-ish surface");
    assert!(mesh.vertices.windows(2).all(|w| w[0] < w[1]), "vertex ids sorted and unique");
    assert!(mesh.vertices.iter().all(|&id| (id as usize) < model.num_vertices()));
    let mut used = vec![false; v];
    let mut seen = HashSet::new();
    for face in &mesh.faces {
        assert!(face.iter().all(|&i| (i as usize) < v), "face {face:?} out of range");
        assert!(face[0] != face[1] && face[1] != face[2] && face[0] != face[2], "degenerate {face:?}");
        let mut key = *face;
        key.sort_unstable();
        assert!(seen.insert(key), "duplicate {face:?}");
        face.iter().for_each(|&i| used[i as usize] = true);
    }
    assert!(used.iter().all(|&u| u), "a kept vertex no face uses");
    assert_eq!(decimate(&model, DEFAULT_CELL_M), mesh, "deterministic");
}

#[test]
fn decimate_to_hits_its_target() {
    let model = open_body();
    for target in [800, 1500, 3000] {
        let n = decimate_to(&model, target).num_vertices();
        assert!(n.abs_diff(target) <= target / 50, "{n} vertices for a target of {target}");
    }
}

/// The camera-frame vertices of a body facing the camera turned by `yaw` (0: facing it), its
/// rest-pose centre `distance_m` ahead, for the full model and the render mesh's subset.
fn posed_pair(
    model: &BodyModel,
    mesh: &RenderMesh,
    betas: &[f64],
    pose_name: &str,
    yaw: f64,
    distance_m: f64,
) -> (Vec<DVec3>, Vec<DVec3>) {
    let mut pose = named_pose(pose_name).unwrap();
    // y-up model → y-down camera: a half turn about x, after the body's own turn about its y.
    let global = DMat3::from_rotation_x(PI) * DMat3::from_rotation_y(yaw);
    pose[..3].copy_from_slice(&axis_angle(&global).to_array());
    let mut params = BodyParams { betas, pose: &pose, scale: 1.0, transl: DVec3::ZERO };
    let centre = {
        let v = model.forward(&params, Vertices::All).vertices;
        let (lo, hi) =
            v.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        0.5 * (lo + hi)
    };
    params.transl = DVec3::new(0.0, 0.0, distance_m) - centre;
    (
        model.forward(&params, Vertices::All).vertices,
        model.forward(&params, Vertices::Subset(&mesh.vertices)).vertices,
    )
}

/// The full body and the render mesh's, rendered on one camera.
struct Comparison {
    /// Intersection over union of the covered pixels.
    iou: f64,
    /// Mean of (coarse − full) depth over the pixels both cover, metres: what the depth term's
    /// mean log-depth sees.
    depth_bias_m: f64,
    /// Mean |coarse − full| depth over those pixels, metres (dominated by grazing edge pixels).
    depth_abs_m: f64,
    /// Pixels the full mesh covers.
    pixels: usize,
}

fn compare(
    camera: &Intrinsics,
    size: (usize, usize),
    full: (&[DVec3], &[[u32; 3]]),
    coarse: (&[DVec3], &[[u32; 3]]),
) -> Comparison {
    let render = |(vertices, faces): (&[DVec3], &[[u32; 3]])| {
        let mut raster = Raster::new(size.0, size.1);
        raster.draw(camera, &[Mesh { vertices, faces, label: 1 }]);
        raster
    };
    let (a, b) = (render(full), render(coarse));
    let (mut both, mut either, mut pixels, mut bias, mut abs) = (0usize, 0usize, 0usize, 0.0, 0.0);
    for i in 0..a.label.len() {
        let (in_a, in_b) = (a.label[i] != NO_LABEL, b.label[i] != NO_LABEL);
        pixels += usize::from(in_a);
        either += usize::from(in_a || in_b);
        if in_a && in_b {
            both += 1;
            bias += b.depth[i] - a.depth[i];
            abs += (b.depth[i] - a.depth[i]).abs();
        }
    }
    let n = both as f64;
    Comparison { iou: n / either as f64, depth_bias_m: bias / n, depth_abs_m: abs / n, pixels }
}

/// One rendered view: which, the comparison, and the IoU of the full mesh against itself shifted
/// sideways by 3 mm (the scale for IoU at this resolution: a person ~35 px tall has so many
/// boundary pixels that a 3 mm shift already costs ~5 %).
struct View {
    name: String,
    c: Comparison,
    shifted_iou: f64,
}

/// Every named pose from the front, the side and three-quarters, for the mean shape, a tall man
/// and a ten-year-old, 4 m from a camera with fx = fy = 78 px on 160 × 90 (the fit's working
/// resolution, a person ~35 px tall) times `scale`.
fn views(model: &BodyModel, mesh: &RenderMesh, scale: f64) -> Vec<View> {
    let size = ((160.0 * scale) as usize, (90.0 * scale) as usize);
    let camera = Intrinsics { fx: 78.0 * scale, fy: 78.0 * scale, cx: 80.0 * scale, cy: 45.0 * scale };
    let mut out = Vec::new();
    for shape in ["mean", "tall_male", "child_10y"] {
        let betas = model.preset(shape).map_or_else(Vec::new, |p| p.betas.clone());
        for pose in POSE_NAMES {
            for (view, yaw) in [("front", 0.0), ("side", FRAC_PI_2), ("3/4", 0.25 * PI)] {
                let (full, coarse) = posed_pair(model, mesh, &betas, pose, yaw, 4.0);
                let c = compare(&camera, size, (&full, &model.faces), (&coarse, &mesh.faces));
                let shifted: Vec<DVec3> = full.iter().map(|&p| p + DVec3::X * 0.003).collect();
                let shifted_iou = compare(&camera, size, (&full, &model.faces), (&shifted, &model.faces)).iou;
                out.push(View { name: format!("{shape} {pose} {view}"), c, shifted_iou });
            }
        }
    }
    out
}

/// Checks every view's IoU above `min_iou` and depth bias under `max_bias_m`, the mean IoU at
/// least the 3 mm shift's, and the mean |bias| under 5 mm.
fn check_fidelity(scale: f64, min_iou: f64, max_bias_m: f64) {
    let model = open_body();
    let mesh = decimate(&model, DEFAULT_CELL_M);
    let views = views(&model, &mesh, scale);
    let mut failures = Vec::new();
    for v in &views {
        println!(
            "{:>26}: IoU {:.4} (3 mm shift {:.4}), depth bias {:+.2} mm, mean |Δ| {:.2} mm, {} px",
            v.name,
            v.c.iou,
            v.shifted_iou,
            1e3 * v.c.depth_bias_m,
            1e3 * v.c.depth_abs_m,
            v.c.pixels
        );
        if v.c.iou <= min_iou || v.c.depth_bias_m.abs() >= max_bias_m {
            failures.push(format!("{}: IoU {:.4}, bias {:+.2} mm", v.name, v.c.iou, 1e3 * v.c.depth_bias_m));
        }
    }
    let n = views.len() as f64;
    let mean = views.iter().map(|v| v.c.iou).sum::<f64>() / n;
    let shifted = views.iter().map(|v| v.shifted_iou).sum::<f64>() / n;
    let bias = views.iter().map(|v| v.c.depth_bias_m.abs()).sum::<f64>() / n;
    println!("mean IoU {mean:.4} (3 mm shift {shifted:.4}), mean |bias| {:.2} mm", 1e3 * bias);
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(mean >= shifted, "mean IoU {mean:.4} below a 3 mm shift's {shifted:.4}");
    assert!(bias < 0.005, "mean |depth bias| {:.2} mm", 1e3 * bias);
}

/// At 1× a hand is 1–2 px wide, and in a few side views a pixel centre that hits the full hand
/// slips past the render mesh's slightly slimmer one to a part 10–30 cm behind: aliasing, not a
/// hole (the same view at 4× matches), so the per-view depth bound is 2 cm here and 1 cm at 2×.
#[test]
fn the_render_mesh_draws_the_full_bodys_silhouette_and_depth_at_working_resolution() {
    check_fidelity(1.0, 0.93, 0.02);
}

#[test]
fn the_render_mesh_draws_the_full_bodys_silhouette_and_depth_at_twice_working_resolution() {
    check_fidelity(2.0, 0.93, 0.01);
}

fn seconds_per_call(mut f: impl FnMut()) -> f64 {
    f();
    let start = Instant::now();
    let mut runs = 0u32;
    while start.elapsed() < Duration::from_millis(1000) {
        f();
        runs += 1;
    }
    start.elapsed().as_secs_f64() / f64::from(runs)
}

/// Not a check: sizes at several cell sizes, the time to decimate, and forward+backward per body
/// (one thread) for the subset against all vertices.
#[test]
#[ignore = "a report; run in release with --ignored --nocapture"]
fn report_sizes_and_timings() {
    let model = open_body();
    println!("open body: {} vertices, {} faces", model.num_vertices(), model.faces.len());
    for cell in [0.02, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05, 0.06, 0.08] {
        let start = Instant::now();
        let mesh = decimate(&model, cell);
        let ms = 1e3 * start.elapsed().as_secs_f64();
        println!(
            "  cell {:>4.1} cm: {:>5} vertices, {:>5} faces ({ms:.1} ms)",
            1e2 * cell,
            mesh.vertices.len(),
            mesh.faces.len()
        );
    }
    for cell in [0.03, 0.035, 0.04, 0.045, 0.05, 0.055] {
        let mesh = decimate(&model, cell);
        for scale in [1.0, 2.0] {
            let views = views(&model, &mesh, scale);
            let n = views.len() as f64;
            let min = views.iter().map(|v| v.c.iou).fold(1.0, f64::min);
            let mean = views.iter().map(|v| v.c.iou).sum::<f64>() / n;
            let bias = views.iter().map(|v| v.c.depth_bias_m.abs()).fold(0.0, f64::max);
            println!(
                "  cell {:.1} cm ({} vertices) at {scale}x: IoU min {min:.4} mean {mean:.4}, max |depth bias| {:.1} mm",
                1e2 * cell,
                mesh.vertices.len(),
                1e3 * bias
            );
        }
    }
    let start = Instant::now();
    let cell = mocap::body::cell_for_target(&model, 1500);
    println!("cell_for_target(1500) = {:.2} cm in {:.0} ms", 1e2 * cell, 1e3 * start.elapsed().as_secs_f64());

    let mesh = decimate(&model, DEFAULT_CELL_M);
    let pose = named_pose("walk").unwrap();
    let betas = model.presets[0].betas.clone();
    let params = BodyParams { betas: &betas, pose: &pose, scale: 1.0, transl: DVec3::new(0.0, 0.0, 4.0) };
    for (name, vertices) in [("all", Vertices::All), ("subset", Vertices::Subset(&mesh.vertices))] {
        let n = model.forward(&params, vertices).vertices.len();
        let d_vertices = vec![DVec3::splat(1e-3); n];
        let d_joints = vec![DVec3::splat(1e-3); 24];
        let forward = seconds_per_call(|| {
            std::hint::black_box(model.forward(&params, vertices));
        });
        let both = seconds_per_call(|| {
            std::hint::black_box(model.forward(&params, vertices));
            std::hint::black_box(model.backward(&params, vertices, &d_vertices, &d_joints));
        });
        println!(
            "  {name:>6} ({n:>5} vertices): forward {:.1} µs, forward+backward {:.1} µs per body",
            1e6 * forward,
            1e6 * both
        );
    }
}

#[test]
fn body_obj_decimate_writes_the_render_mesh_and_rejects_a_bad_cell() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("coarse.obj");
    let model_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
    let run = |cell: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_mocap"))
            .args([
                "body",
                "obj",
                model_path.to_str().unwrap(),
                "--out",
                obj.to_str().unwrap(),
                "--decimate",
                cell,
            ])
            .output()
            .unwrap()
    };
    let out = run("0.045");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mesh = decimate(&open_body(), 0.045);
    let text = std::fs::read_to_string(&obj).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), mesh.vertices.len());
    assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), mesh.faces.len());
    let out = run("0");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--decimate"));
}
