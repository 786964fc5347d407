// Linear blend skinning over a subset of the body model's vertices, for many bodies at once, and
// its vector-Jacobian product. The GPU twin of the vertex loops of `src/body/lbs.rs`
// (`forward_chunk` and `backward_chunk`); the per-body kinematic chain (24 joints) stays on the
// CPU, which uploads each body's joint transforms.
//
// Entry points:
//   pose        one invocation per (vertex, body): Ṽ = s·(Σ_k w_k A_k)·(T + S·β + P·f) + Γ
//   records     one invocation per (vertex, body): what each vertex gives the backward sums
//   accumulate  one workgroup per (sum, body): a sum over the vertices in a fixed order (a
//               strided partial per thread, then a fixed tree), so the bits do not depend on
//               scheduling; no float atomics.

struct Sizes {
    // Vertices posed per body (the subset's length).
    count: u32,
    // Bodies in this dispatch.
    bodies: u32,
    // Shape coefficients per body (the model's B; a body's missing ones are uploaded as 0).
    betas: u32,
    // 1 when the model has pose correctives (then `posedirs` holds them).
    correctives: u32,
    // Vertices of the model (the number of offsets in `skin_rows` is one more).
    model_vertices: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

const FEATURES: u32 = 207u;
const JOINTS: u32 = 24u;
// Per body: B betas, 207 pose features, 24 × (R column-major 9, t 3), then s, Γx, Γy, Γz.
fn body_stride() -> u32 {
    return sizes.betas + FEATURES + JOINTS * 12u + 4u;
}
// Per (body, vertex) record of the backward pass: dL/dṼ, g = s·dL/dṼ, v_p, dp = Rᵀg, dL/ds.
const RECORD: u32 = 13u;
// The sums of one body, in this order: s, Γ (3), A's rotations (24 × 9, [k][row][column]),
// A's translations (24 × 3), β (B), pose features (207, only with correctives).
const SUM_SKIN_R: u32 = 4u;
const SUM_SKIN_T: u32 = 220u;
const SUM_BETAS: u32 = 292u;

@group(0) @binding(0) var<uniform> sizes: Sizes;
// Model vertex id of each posed vertex.
@group(0) @binding(1) var<storage, read> subset: array<u32>;
// Per model vertex: the template (3), then the shape directions of x (B), y (B) and z (B).
@group(0) @binding(2) var<storage, read> shape: array<f32>;
// Per model vertex: the correctives of x (207), y (207), z (207); one dummy value without them.
@group(0) @binding(3) var<storage, read> posedirs: array<f32>;
// Skinning weights as sparse rows: V + 1 offsets, then the joint of every entry.
@group(0) @binding(4) var<storage, read> skin_rows: array<u32>;
@group(0) @binding(5) var<storage, read> skin_weight: array<f32>;
@group(0) @binding(6) var<storage, read> body: array<f32>;
@group(0) @binding(7) var<storage, read_write> posed: array<f32>;
@group(0) @binding(8) var<storage, read> d_posed: array<f32>;
@group(0) @binding(9) var<storage, read_write> record: array<f32>;
@group(0) @binding(10) var<storage, read> record_in: array<f32>;
@group(0) @binding(11) var<storage, read_write> sums: array<f32>;

// Steps 1 and 3: the shaped, pose-corrected rest position of model vertex `v` for body `n`.
fn rest_vertex(v: u32, n: u32) -> vec3<f32> {
    let b = sizes.betas;
    let base = v * (3u + 3u * b);
    let at = n * body_stride();
    var p = vec3<f32>(shape[base], shape[base + 1u], shape[base + 2u]);
    for (var k = 0u; k < b; k++) {
        let beta = body[at + k];
        p += vec3<f32>(shape[base + 3u + k], shape[base + 3u + b + k], shape[base + 3u + 2u * b + k]) * beta;
    }
    if sizes.correctives != 0u {
        let row = v * 3u * FEATURES;
        let f = at + b;
        for (var m = 0u; m < FEATURES; m++) {
            let w = body[f + m];
            p += vec3<f32>(posedirs[row + m], posedirs[row + FEATURES + m], posedirs[row + 2u * FEATURES + m]) * w;
        }
    }
    return p;
}

struct Blend {
    r: mat3x3<f32>,
    t: vec3<f32>,
}

// Step 5's blended transform Σ_k w_k A_k of model vertex `v` for body `n`.
fn blend(v: u32, n: u32) -> Blend {
    let transforms = n * body_stride() + sizes.betas + FEATURES;
    var r = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    var t = vec3<f32>(0.0);
    for (var e = skin_rows[v]; e < skin_rows[v + 1u]; e++) {
        let k = skin_rows[sizes.model_vertices + 1u + e];
        let w = skin_weight[e];
        let a = transforms + k * 12u;
        r += mat3x3<f32>(
            vec3<f32>(body[a], body[a + 1u], body[a + 2u]),
            vec3<f32>(body[a + 3u], body[a + 4u], body[a + 5u]),
            vec3<f32>(body[a + 6u], body[a + 7u], body[a + 8u]),
        ) * w;
        t += vec3<f32>(body[a + 9u], body[a + 10u], body[a + 11u]) * w;
    }
    return Blend(r, t);
}

// The weight of joint `k` in model vertex `v`'s row (0 when the row has none).
fn weight_of(v: u32, k: u32) -> f32 {
    let start = sizes.model_vertices + 1u;
    for (var e = skin_rows[v]; e < skin_rows[v + 1u]; e++) {
        if skin_rows[start + e] == k {
            return skin_weight[e];
        }
    }
    return 0.0;
}

fn place(n: u32) -> vec4<f32> {
    let at = n * body_stride() + sizes.betas + FEATURES + JOINTS * 12u;
    return vec4<f32>(body[at], body[at + 1u], body[at + 2u], body[at + 3u]);
}

@compute @workgroup_size(64)
fn pose(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let n = id.y;
    if i >= sizes.count || n >= sizes.bodies {
        return;
    }
    let v = subset[i];
    let x = rest_vertex(v, n);
    let a = blend(v, n);
    let s = place(n);
    let out = (a.r * x + a.t) * s.x + s.yzw;
    let o = (n * sizes.count + i) * 3u;
    posed[o] = out.x;
    posed[o + 1u] = out.y;
    posed[o + 2u] = out.z;
}

@compute @workgroup_size(64)
fn records(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let n = id.y;
    if i >= sizes.count || n >= sizes.bodies {
        return;
    }
    let o = (n * sizes.count + i) * 3u;
    let dv = vec3<f32>(d_posed[o], d_posed[o + 1u], d_posed[o + 2u]);
    let v = subset[i];
    let x = rest_vertex(v, n);
    let a = blend(v, n);
    let s = place(n).x;
    let g = dv * s;
    let dp = transpose(a.r) * g;
    let r = (n * sizes.count + i) * RECORD;
    record[r] = dv.x;
    record[r + 1u] = dv.y;
    record[r + 2u] = dv.z;
    record[r + 3u] = g.x;
    record[r + 4u] = g.y;
    record[r + 5u] = g.z;
    record[r + 6u] = x.x;
    record[r + 7u] = x.y;
    record[r + 8u] = x.z;
    record[r + 9u] = dp.x;
    record[r + 10u] = dp.y;
    record[r + 11u] = dp.z;
    record[r + 12u] = dot(dv, a.r * x + a.t);
}

// What vertex i of body n adds to sum `slot`.
fn term(slot: u32, i: u32, n: u32) -> f32 {
    let r = (n * sizes.count + i) * RECORD;
    if slot == 0u {
        return record_in[r + 12u];
    }
    if slot < SUM_SKIN_R {
        return record_in[r + slot - 1u];
    }
    let v = subset[i];
    if slot < SUM_SKIN_T {
        let e = slot - SUM_SKIN_R;
        let k = e / 9u;
        let row = (e % 9u) / 3u;
        let column = e % 3u;
        return weight_of(v, k) * record_in[r + 3u + row] * record_in[r + 6u + column];
    }
    if slot < SUM_BETAS {
        let e = slot - SUM_SKIN_T;
        return weight_of(v, e / 3u) * record_in[r + 3u + e % 3u];
    }
    let dp = vec3<f32>(record_in[r + 9u], record_in[r + 10u], record_in[r + 11u]);
    let b = sizes.betas;
    if slot < SUM_BETAS + b {
        let k = slot - SUM_BETAS;
        let base = v * (3u + 3u * b) + 3u;
        return shape[base + k] * dp.x + shape[base + b + k] * dp.y + shape[base + 2u * b + k] * dp.z;
    }
    let m = slot - SUM_BETAS - b;
    let row = v * 3u * FEATURES;
    return posedirs[row + m] * dp.x + posedirs[row + FEATURES + m] * dp.y + posedirs[row + 2u * FEATURES + m] * dp.z;
}

const THREADS: u32 = 64u;
var<workgroup> partial: array<f32, 64>;

@compute @workgroup_size(64)
fn accumulate(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let slot = group.x;
    let n = group.y;
    var total = 0.0;
    if n < sizes.bodies {
        for (var i = lane; i < sizes.count; i += THREADS) {
            total += term(slot, i, n);
        }
    }
    partial[lane] = total;
    workgroupBarrier();
    for (var half = THREADS / 2u; half > 0u; half /= 2u) {
        if lane < half {
            partial[lane] += partial[lane + half];
        }
        workgroupBarrier();
    }
    if lane == 0u && n < sizes.bodies {
        sums[n * (SUM_BETAS + sizes.betas + FEATURES * sizes.correctives) + slot] = partial[0];
    }
}
