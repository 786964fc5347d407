// The joints term of every person-frame at once: each body's COCO-17 points from its posed joints
// and posed vertices, projected through the pinhole camera, against the tracked keypoints, with
// the term's value and its gradient with respect to the joints and the vertices the points read.
// The GPU twin of `src/fit/energy/joints.rs` (`person_frame`: `JointSet::evaluate`, `energy`,
// `JointSet::backward`), operation for operation.
//
// Entry point:
//   joints      one invocation per body: its 17 points in order, so each body's sums are taken
//               in the CPU's order and nothing is shared between invocations

// The float type of every value: f32, or f64 where the adapter has it (`src/gpu/precision.rs`
// swaps this line).
alias real = f32;

struct Sizes {
    // Vertices posed per body (skinning.wgsl's `count`).
    count: u32,
    // Bodies in this dispatch.
    bodies: u32,
    // Points of the set (17).
    points: u32,
    // The set's support vertices.
    support: u32,
}

const JOINTS: u32 = 24u;
// A row's source with this bit set is a support vertex (the rest of it is its slot), else a joint.
const VERTEX: u32 = 0x80000000u;
// Per body: fx, fy, cx, cy, the image's width and height in pixels, the lowest confidence that
// counts, σ² of the robust loss (< 0: the plain square), the weight λ; then Γ (3), the posed
// joints (24 × 3) and each point's keypoint (x, y, confidence).
const CONSTANTS: u32 = 9u;
fn frame_stride() -> u32 {
    return CONSTANTS + 3u + JOINTS * 3u + 3u * sizes.points;
}
// Per body: the value, dE/d(joints) (24 × 3), dE/d(support vertices) (3 per vertex).
fn out_stride() -> u32 {
    return 1u + JOINTS * 3u + 3u * sizes.support;
}

@group(0) @binding(0) var<uniform> sizes: Sizes;
// The set's rows: points + 1 offsets, then each entry's source.
@group(0) @binding(1) var<storage, read> rows: array<u32>;
@group(0) @binding(2) var<storage, read> row_weight: array<real>;
// Where each support vertex is among the posed vertices.
@group(0) @binding(3) var<storage, read> support: array<u32>;
// skinning.wgsl's posed vertices, [body][vertex][3], each less its body's Γ.
@group(0) @binding(4) var<storage, read> posed: array<real>;
@group(0) @binding(5) var<storage, read> frame: array<real>;
@group(0) @binding(6) var<storage, read_write> out: array<real>;

fn vec_at(base: u32) -> vec3<real> {
    return vec3<real>(frame[base], frame[base + 1u], frame[base + 2u]);
}

// Where entry `e`'s source is in the body's output (after the value).
fn out_slot(source: u32) -> u32 {
    if (source & VERTEX) != 0u {
        return 1u + JOINTS * 3u + 3u * (source & ~VERTEX);
    }
    return 1u + 3u * source;
}

@compute @workgroup_size(64)
fn joints(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = id.x;
    if n >= sizes.bodies {
        return;
    }
    let f = n * frame_stride();
    let o = n * out_stride();
    for (var c = 0u; c < out_stride(); c++) {
        out[o + c] = 0.0;
    }
    let fx = frame[f];
    let fy = frame[f + 1u];
    let cx = frame[f + 2u];
    let cy = frame[f + 3u];
    let w = frame[f + 4u];
    let h = frame[f + 5u];
    let min_confidence = frame[f + 6u];
    let sigma2 = frame[f + 7u];
    let weight = frame[f + 8u];
    let gamma = vec_at(f + CONSTANTS);
    let first_joint = f + CONSTANTS + 3u;
    let first_keypoint = first_joint + JOINTS * 3u;
    var value: real = 0.0;
    let entries = sizes.points + 1u;
    for (var p = 0u; p < sizes.points; p++) {
        // The point: Σ w·source, from zero, in the row's order.
        var q = vec3<real>(0.0);
        for (var e = rows[p]; e < rows[p + 1u]; e++) {
            let source = rows[entries + e];
            var x: vec3<real>;
            if (source & VERTEX) != 0u {
                let v = (n * sizes.count + support[source & ~VERTEX]) * 3u;
                x = vec3<real>(posed[v], posed[v + 1u], posed[v + 2u]) + gamma;
            } else {
                x = vec_at(first_joint + 3u * source);
            }
            q += x * row_weight[e];
        }
        let kp = vec_at(first_keypoint + 3u * p);
        if kp.z < min_confidence || q.z <= 1e-3 {
            continue;
        }
        let ru = (fx * q.x / q.z + cx - kp.x) / w;
        let rv = (fy * q.y / q.z + cy - kp.y) / h;
        let r2 = ru * ru + rv * rv;
        // ρ(r²) and dρ/d(r²): Geman-McClure, or the square.
        var rho = r2;
        var slope: real = 1.0;
        if sigma2 >= 0.0 {
            rho = r2 * sigma2 / (sigma2 + r2);
            let t = sigma2 / (sigma2 + r2);
            slope = t * t;
        }
        value += weight * rho;
        let du = vec3<real>(fx / q.z, 0.0, -fx * q.x / (q.z * q.z)) / w;
        let dv = vec3<real>(0.0, fy / q.z, -fy * q.y / (q.z * q.z)) / h;
        let d = (du * ru + dv * rv) * (2.0 * weight * slope);
        for (var e = rows[p]; e < rows[p + 1u]; e++) {
            let slot = o + out_slot(rows[entries + e]);
            let g = d * row_weight[e];
            out[slot] += g.x;
            out[slot + 1u] += g.y;
            out[slot + 2u] += g.z;
        }
    }
    out[o] = value;
}
