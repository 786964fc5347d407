// Linear blend skinning over a subset of the body model's vertices, for many bodies at once, and
// its vector-Jacobian product. The GPU twin of the vertex loops of `src/body/lbs.rs`
// (`forward_chunk` and `backward_chunk`); the per-body kinematic chain (24 joints) stays on the
// CPU, which uploads each body's joint transforms.
//
// Entry points:
//   pose        one invocation per (vertex, body): Ṽ − Γ = s·(Σ_k w_k A_k)·(T + S·β + P·f)
//   records     one invocation per (vertex, body): what each vertex gives the backward sums
//   partials    one workgroup per (block of 64 vertices, body): the block's part of each sum
//   reduce      one invocation per (sum, body): the blocks' parts added in order
// Every sum is taken in a fixed order, so the bits do not depend on scheduling.

// The float type of every value: f32, or f64 where the adapter has it (`src/gpu/skinning.rs`
// swaps this line), which keeps the GPU's fit within float summation order of the CPU's.
alias real = f32;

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
@group(0) @binding(2) var<storage, read> shape: array<real>;
// Per model vertex: the correctives of x (207), y (207), z (207); one dummy value without them.
@group(0) @binding(3) var<storage, read> posedirs: array<real>;
// Skinning weights as sparse rows: V + 1 offsets, then the joint of every entry.
@group(0) @binding(4) var<storage, read> skin_rows: array<u32>;
@group(0) @binding(5) var<storage, read> skin_weight: array<real>;
@group(0) @binding(6) var<storage, read> body: array<real>;
@group(0) @binding(7) var<storage, read_write> posed: array<real>;
@group(0) @binding(8) var<storage, read> d_posed: array<real>;
@group(0) @binding(9) var<storage, read_write> record: array<real>;
@group(0) @binding(10) var<storage, read> record_in: array<real>;
@group(0) @binding(11) var<storage, read_write> sums: array<real>;
@group(0) @binding(12) var<storage, read_write> partial_sums: array<real>;

// Steps 1 and 3: the shaped, pose-corrected rest position of model vertex `v` for body `n`.
fn rest_vertex(v: u32, n: u32) -> vec3<real> {
    let b = sizes.betas;
    let base = v * (3u + 3u * b);
    let at = n * body_stride();
    var p = vec3<real>(shape[base], shape[base + 1u], shape[base + 2u]);
    for (var k = 0u; k < b; k++) {
        let beta = body[at + k];
        p += vec3<real>(shape[base + 3u + k], shape[base + 3u + b + k], shape[base + 3u + 2u * b + k]) * beta;
    }
    if sizes.correctives != 0u {
        let row = v * 3u * FEATURES;
        let f = at + b;
        for (var m = 0u; m < FEATURES; m++) {
            let w = body[f + m];
            p += vec3<real>(posedirs[row + m], posedirs[row + FEATURES + m], posedirs[row + 2u * FEATURES + m]) * w;
        }
    }
    return p;
}

struct Blend {
    r: mat3x3<real>,
    t: vec3<real>,
}

// Step 5's blended transform Σ_k w_k A_k of model vertex `v` for body `n`.
fn blend(v: u32, n: u32) -> Blend {
    let transforms = n * body_stride() + sizes.betas + FEATURES;
    var r = mat3x3<real>(vec3<real>(0.0), vec3<real>(0.0), vec3<real>(0.0));
    var t = vec3<real>(0.0);
    for (var e = skin_rows[v]; e < skin_rows[v + 1u]; e++) {
        let k = skin_rows[sizes.model_vertices + 1u + e];
        let w = skin_weight[e];
        let a = transforms + k * 12u;
        r += mat3x3<real>(
            vec3<real>(body[a], body[a + 1u], body[a + 2u]),
            vec3<real>(body[a + 3u], body[a + 4u], body[a + 5u]),
            vec3<real>(body[a + 6u], body[a + 7u], body[a + 8u]),
        ) * w;
        t += vec3<real>(body[a + 9u], body[a + 10u], body[a + 11u]) * w;
    }
    return Blend(r, t);
}

// The weight of joint `k` in model vertex `v`'s row (0 when the row has none).
fn weight_of(v: u32, k: u32) -> real {
    let start = sizes.model_vertices + 1u;
    for (var e = skin_rows[v]; e < skin_rows[v + 1u]; e++) {
        if skin_rows[start + e] == k {
            return skin_weight[e];
        }
    }
    return 0.0;
}

fn place(n: u32) -> vec4<real> {
    let at = n * body_stride() + sizes.betas + FEATURES + JOINTS * 12u;
    return vec4<real>(body[at], body[at + 1u], body[at + 2u], body[at + 3u]);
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
    // Relative to Γ, which the CPU adds in f64: camera-frame positions metres away would lose
    // real's digits to the translation.
    let out = (a.r * x + a.t) * s.x;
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
    let dv = vec3<real>(d_posed[o], d_posed[o + 1u], d_posed[o + 2u]);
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

// The backward sums in two deterministic passes, with no float atomics: `partials` sums each
// block of 64 vertices (one workgroup per block and body; each thread owns some sums and adds
// the block's vertices in order), then `reduce` adds the blocks in order. A joint's sums only
// see the vertices skinned to it, so the 24 joint-owning threads skip most of the block.
const BLOCK: u32 = 64u;
var<workgroup> block_record: array<real, 832>; // BLOCK × RECORD
var<workgroup> block_vertex: array<u32, 64>;

fn sums_per_body() -> u32 {
    return SUM_BETAS + sizes.betas + FEATURES * sizes.correctives;
}

fn blocks() -> u32 {
    return (sizes.count + BLOCK - 1u) / BLOCK;
}

// Vertices of block `b` (the last block may be short).
fn block_len(b: u32) -> u32 {
    return min(BLOCK, sizes.count - b * BLOCK);
}

// What the block's vertex j adds to linear sum q (s, Γ, then β and the pose features).
fn linear_term(q: u32, j: u32) -> real {
    let r = j * RECORD;
    if q == 0u {
        return block_record[r + 12u];
    }
    if q < 4u {
        return block_record[r + q - 1u];
    }
    let v = block_vertex[j];
    let dp = vec3<real>(block_record[r + 9u], block_record[r + 10u], block_record[r + 11u]);
    let b = sizes.betas;
    if q < 4u + b {
        let k = q - 4u;
        let base = v * (3u + 3u * b) + 3u;
        return shape[base + k] * dp.x + shape[base + b + k] * dp.y + shape[base + 2u * b + k] * dp.z;
    }
    let m = q - 4u - b;
    let row = v * 3u * FEATURES;
    return posedirs[row + m] * dp.x + posedirs[row + FEATURES + m] * dp.y + posedirs[row + 2u * FEATURES + m] * dp.z;
}

@compute @workgroup_size(64)
fn partials(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let b = group.x;
    let n = group.y;
    let len = block_len(b);
    // Stage the block's records and vertex ids.
    if lane < len {
        let i = b * BLOCK + lane;
        let source = (n * sizes.count + i) * RECORD;
        for (var c = 0u; c < RECORD; c++) {
            block_record[lane * RECORD + c] = record_in[source + c];
        }
        block_vertex[lane] = subset[i];
    }
    workgroupBarrier();
    let out = (n * blocks() + b) * sums_per_body();
    if lane < JOINTS {
        // This joint's A rotation (9) and translation (3) sums.
        var r = mat3x3<real>(vec3<real>(0.0), vec3<real>(0.0), vec3<real>(0.0));
        var t = vec3<real>(0.0);
        for (var j = 0u; j < len; j++) {
            let w = weight_of(block_vertex[j], lane);
            if w != 0.0 {
                let at = j * RECORD;
                let g = vec3<real>(block_record[at + 3u], block_record[at + 4u], block_record[at + 5u]) * w;
                let x = vec3<real>(block_record[at + 6u], block_record[at + 7u], block_record[at + 8u]);
                // Column c of g xᵀ is g·x_c.
                r += mat3x3<real>(g * x.x, g * x.y, g * x.z);
                t += g;
            }
        }
        for (var row = 0u; row < 3u; row++) {
            for (var column = 0u; column < 3u; column++) {
                partial_sums[out + SUM_SKIN_R + lane * 9u + row * 3u + column] = r[column][row];
            }
            partial_sums[out + SUM_SKIN_T + lane * 3u + row] = t[row];
        }
    } else {
        let linear = 4u + sizes.betas + FEATURES * sizes.correctives;
        for (var q = lane - JOINTS; q < linear; q += BLOCK - JOINTS) {
            var total: real = 0.0;
            for (var j = 0u; j < len; j++) {
                total += linear_term(q, j);
            }
            let slot = select(SUM_BETAS + q - 4u, q, q < 4u);
            partial_sums[out + slot] = total;
        }
    }
}

@compute @workgroup_size(64)
fn reduce(@builtin(global_invocation_id) id: vec3<u32>) {
    let slot = id.x;
    let n = id.y;
    let per_body = sums_per_body();
    if slot >= per_body || n >= sizes.bodies {
        return;
    }
    var total: real = 0.0;
    for (var b = 0u; b < blocks(); b++) {
        total += partial_sums[(n * blocks() + b) * per_body + slot];
    }
    sums[n * per_body + slot] = total;
}
