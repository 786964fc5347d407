// The temporal term of every pair of consecutive frames at once: each body's vertices of the
// temporal subset against the body before it, their motion against the filtered motion (the
// targets), with the value of each pair and each body's gradient (of which the fit keeps the
// pose's part). The GPU twin of `src/fit/energy/temporal.rs` (`energy`), operation for operation.
//
// Entry points:
//   values      one invocation per body: the pair that ends at it, its vertices in order
//   gradients   one invocation per (temporal vertex, body): what the pair ending at the body and
//               the pair starting at it give the vertex, in the CPU's order (its pairs in turn)
// A pair is two neighbours in this dispatch, so nothing is shared between invocations.

// The float type of every value: f32, or f64 where the adapter has it (`src/gpu/precision.rs`
// swaps this line).
alias real = f32;

struct Sizes {
    // Vertices posed per body (skinning.wgsl's `count`).
    count: u32,
    // Bodies in this dispatch.
    bodies: u32,
    // Vertices of the temporal subset.
    temporal: u32,
    _pad: u32,
}

// Per body: 1 when the body and the one before it are a pair, the term's weight per vertex
// (λ·V_ref/V), the body's Γ (3), then the pair's target motion (3 per temporal vertex).
const HEAD: u32 = 5u;
fn pair_stride() -> u32 {
    return HEAD + 3u * sizes.temporal;
}

@group(0) @binding(0) var<uniform> sizes: Sizes;
// Where each temporal vertex is among the posed vertices.
@group(0) @binding(1) var<storage, read> slots: array<u32>;
// skinning.wgsl's posed vertices, [body][vertex][3], each less its body's Γ.
@group(0) @binding(2) var<storage, read> posed: array<real>;
@group(0) @binding(3) var<storage, read> pairs: array<real>;
@group(0) @binding(4) var<storage, read_write> pair_value: array<real>;
@group(0) @binding(5) var<storage, read_write> gradient: array<real>;

fn is_pair(n: u32) -> bool {
    return pairs[n * pair_stride()] != 0.0;
}

// Temporal vertex v of body n, Γ added.
fn vertex(n: u32, v: u32) -> vec3<real> {
    let at = (n * sizes.count + slots[v]) * 3u;
    let g = n * pair_stride() + 2u;
    return vec3<real>(posed[at] + pairs[g], posed[at + 1u] + pairs[g + 1u], posed[at + 2u] + pairs[g + 2u]);
}

// r = (V_n[v] − V_{n−1}[v]) − Δ̄: the residual of the pair ending at body n.
fn residual(n: u32, v: u32) -> vec3<real> {
    let t = n * pair_stride() + HEAD + 3u * v;
    return vertex(n, v) - vertex(n - 1u, v) - vec3<real>(pairs[t], pairs[t + 1u], pairs[t + 2u]);
}

@compute @workgroup_size(64)
fn values(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = id.x;
    if n >= sizes.bodies {
        return;
    }
    var value: real = 0.0;
    if is_pair(n) {
        for (var v = 0u; v < sizes.temporal; v++) {
            let r = residual(n, v);
            value += r.x * r.x + r.y * r.y + r.z * r.z;
        }
        value = pairs[n * pair_stride() + 1u] * value;
    }
    pair_value[n] = value;
}

@compute @workgroup_size(64)
fn gradients(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    let n = id.y;
    if v >= sizes.temporal || n >= sizes.bodies {
        return;
    }
    var d = vec3<real>(0.0);
    if is_pair(n) {
        d += residual(n, v) * (2.0 * pairs[n * pair_stride() + 1u]);
    }
    if n + 1u < sizes.bodies && is_pair(n + 1u) {
        d -= residual(n + 1u, v) * (2.0 * pairs[(n + 1u) * pair_stride() + 1u]);
    }
    let o = (n * sizes.temporal + v) * 3u;
    gradient[o] = d.x;
    gradient[o + 1u] = d.y;
    gradient[o + 2u] = d.z;
}
