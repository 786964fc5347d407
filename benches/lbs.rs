//! LBS throughput: bodies per second, forward and forward+backward, single- and multi-threaded,
//! for the open body model and the 6890-vertex SMPL-size synthetic model, with the FLOP count per
//! body and the fraction of the machine's peak it reaches. Not a test: `cargo bench --bench lbs`.
//!
//! Peak is taken as cores × clock × 32 double-precision FLOP per cycle (two AVX-512 FMA units);
//! pass `MOCAP_PEAK_GFLOPS` to use another figure.

use std::path::Path;
use std::time::{Duration, Instant};

use glam::DVec3;
use mocap::body::synthetic::{synthetic_smpl, uniform};
use mocap::body::{BodyModel, BodyParams, DEFAULT_CELL_M, NUM_POSE_FEATURES, Vertices, decimate};

const BODIES: usize = 256;

/// Multiply-adds count 2 FLOP.
fn flops(model: &BodyModel) -> (f64, f64) {
    let v = model.num_vertices() as f64;
    let b = model.num_betas() as f64;
    let nnz = model.skinning().nnz() as f64;
    let shape = v * 3.0 * b * 2.0;
    let correctives =
        if model.has_pose_correctives() { v * 3.0 * NUM_POSE_FEATURES as f64 * 2.0 } else { 0.0 };
    let blend = nnz * 12.0 * 2.0;
    let apply = v * (12.0 * 2.0 + 6.0);
    let forward = shape + correctives + blend + apply;
    // Backward recomputes the forward's per-vertex work, then the transposed products.
    let backward = forward + nnz * 12.0 * 2.0 + v * 18.0 + shape + correctives;
    (forward, forward + backward)
}

fn time_per_iteration(mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let start = Instant::now();
    let mut runs = 0u32;
    while start.elapsed() < Duration::from_millis(1500) {
        f();
        runs += 1;
    }
    start.elapsed().as_secs_f64() / f64::from(runs)
}

/// `BODIES` seeded (β, θ) pairs: shapes in [−1, 1], joint angles within ±0.6 rad.
fn random_bodies(model: &BodyModel) -> Vec<(Vec<f64>, Vec<f64>)> {
    (0..BODIES)
        .map(|n| {
            let betas =
                (0..model.num_betas()).map(|k| 2.0 * uniform(20, (n * 16 + k) as u64) - 1.0).collect();
            let pose = (0..72).map(|k| 1.2 * (uniform(21, (n * 72 + k) as u64) - 0.5)).collect();
            (betas, pose)
        })
        .collect()
}

fn bench(name: &str, model: &BodyModel, peak_gflops: f64) {
    let inputs = random_bodies(model);
    let params: Vec<BodyParams> = inputs
        .iter()
        .map(|(b, t)| BodyParams { betas: b, pose: t, scale: 1.0, transl: DVec3::new(0.0, 0.0, 3.0) })
        .collect();
    let d_vertices: Vec<Vec<DVec3>> = vec![vec![DVec3::splat(1e-3); model.num_vertices()]; BODIES];
    let d_joints: Vec<Vec<DVec3>> = vec![vec![DVec3::splat(1e-3); 24]; BODIES];
    let (fwd_flops, both_flops) = flops(model);
    println!(
        "{name}: {} vertices, {} skinning influences, correctives: {}; {:.2} MFLOP forward, {:.2} MFLOP forward+backward per body",
        model.num_vertices(),
        model.skinning().nnz(),
        model.has_pose_correctives(),
        fwd_flops / 1e6,
        both_flops / 1e6
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for threads in [1, cores] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        let forward = pool.install(|| {
            time_per_iteration(|| {
                std::hint::black_box(model.forward_batch(&params, Vertices::All));
            })
        });
        let both = pool.install(|| {
            time_per_iteration(|| {
                std::hint::black_box(model.forward_batch(&params, Vertices::All));
                std::hint::black_box(model.backward_batch(&params, Vertices::All, &d_vertices, &d_joints));
            })
        });
        let peak = peak_gflops * threads as f64 / cores as f64;
        for (what, seconds, flop) in [("forward", forward, fwd_flops), ("forward+backward", both, both_flops)]
        {
            let rate = BODIES as f64 / seconds;
            let gflops = rate * flop / 1e9;
            println!(
                "  {threads} thread(s) {what:<17} {rate:>9.0} bodies/s  {gflops:>6.2} GFLOP/s  {:>5.1} % of peak ({peak:.0} GFLOP/s)",
                100.0 * gflops / peak
            );
        }
    }
}

/// Forward+backward over all vertices against the default render mesh's subset (what the fit's
/// depth and silhouette terms pose), all cores.
fn bench_render_mesh(model: &BodyModel) {
    let mesh = decimate(model, DEFAULT_CELL_M);
    let inputs = random_bodies(model);
    let params: Vec<BodyParams> = inputs
        .iter()
        .map(|(b, t)| BodyParams { betas: b, pose: t, scale: 1.0, transl: DVec3::new(0.0, 0.0, 3.0) })
        .collect();
    let d_joints: Vec<Vec<DVec3>> = vec![vec![DVec3::splat(1e-3); 24]; BODIES];
    for (what, vertices) in
        [("all vertices", Vertices::All), ("render mesh", Vertices::Subset(&mesh.vertices))]
    {
        let n = model.forward(&params[0], vertices).vertices.len();
        let d_vertices: Vec<Vec<DVec3>> = vec![vec![DVec3::splat(1e-3); n]; BODIES];
        let seconds = time_per_iteration(|| {
            std::hint::black_box(model.forward_batch(&params, vertices));
            std::hint::black_box(model.backward_batch(&params, vertices, &d_vertices, &d_joints));
        });
        println!("  forward+backward, {what} ({n} vertices): {:>9.0} bodies/s", BODIES as f64 / seconds);
    }
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let clock_ghz = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("cpu MHz"))
                .and_then(|l| l.split(':').nth(1)?.trim().parse::<f64>().ok())
        })
        .map_or(2.5, |mhz| mhz / 1000.0);
    let peak = std::env::var("MOCAP_PEAK_GFLOPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cores * clock_ghz * 32.0);
    println!(
        "machine: {cores} cores at {clock_ghz:.2} GHz, peak taken as {peak:.0} GFLOP/s (f64); {BODIES} bodies per batch"
    );
    let open = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
    match BodyModel::load(&open) {
        Ok(model) => {
            bench("open-body", &model, peak);
            bench_render_mesh(&model);
        }
        Err(e) => println!("open-body: skipped ({e})"),
    }
    bench("synthetic-smpl (with correctives)", &synthetic_smpl(), peak);
    bench("synthetic-smpl (plain LBS)", &synthetic_smpl().without_pose_correctives(), peak);
}
