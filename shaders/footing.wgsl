// The lowest posed vertex of every body along gravity, the vertex the contact, floor and slip
// terms hold: the GPU twin of `src/fit/energy/contact.rs` (`lowest`). Of equal heights the last
// vertex wins, as there; heights are computed as there (Γ added to the vertex, then the dot
// product in x, y, z order), so the choice is the CPU's for the same positions.
//
// Entry point:
//   lowest      one workgroup per body: each lane scans every 64th vertex in order, then the
//               lanes' bests are reduced in a tree; (height, index) pairs are compared whole, so
//               the order of the reduction cannot change the result

// The float type of every value: f32, or f64 where the adapter has it (`src/gpu/precision.rs`
// swaps this line).
alias real = f32;

struct Sizes {
    // Vertices posed per body (skinning.wgsl's `count`).
    count: u32,
    // Bodies in this dispatch.
    bodies: u32,
    _pad0: u32,
    _pad1: u32,
}

const LANES: u32 = 64u;

@group(0) @binding(0) var<uniform> sizes: Sizes;
// skinning.wgsl's posed vertices, [body][vertex][3], each less its body's Γ.
@group(0) @binding(1) var<storage, read> posed: array<real>;
// Gravity (3, a unit vector pointing down), then each body's Γ (3).
@group(0) @binding(2) var<storage, read> placement: array<real>;
// Per body: the index of its lowest vertex.
@group(0) @binding(3) var<storage, read_write> lowest_vertex: array<u32>;

var<workgroup> best_height: array<real, 64>;
var<workgroup> best_index: array<u32, 64>;
var<workgroup> found: array<u32, 64>;

// Whether (h, i) is lower along gravity than (best_h, best_i): higher along g, or as high and later.
fn beats(h: real, i: u32, best_h: real, best_i: u32) -> bool {
    return h > best_h || (h == best_h && i > best_i);
}

@compute @workgroup_size(64)
fn lowest(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let n = group.x;
    let g = vec3<real>(placement[0], placement[1], placement[2]);
    let t = 3u + 3u * n;
    let gamma = vec3<real>(placement[t], placement[t + 1u], placement[t + 2u]);
    var h_best: real = 0.0;
    var i_best = 0u;
    var any = 0u;
    for (var i = lane; i < sizes.count; i += LANES) {
        let o = (n * sizes.count + i) * 3u;
        let v = vec3<real>(posed[o] + gamma.x, posed[o + 1u] + gamma.y, posed[o + 2u] + gamma.z);
        let h = g.x * v.x + g.y * v.y + g.z * v.z;
        if any == 0u || beats(h, i, h_best, i_best) {
            h_best = h;
            i_best = i;
            any = 1u;
        }
    }
    best_height[lane] = h_best;
    best_index[lane] = i_best;
    found[lane] = any;
    workgroupBarrier();
    for (var half = LANES / 2u; half > 0u; half /= 2u) {
        if lane < half {
            let other = lane + half;
            let take = found[other] != 0u
                && (found[lane] == 0u || beats(best_height[other], best_index[other], best_height[lane], best_index[lane]));
            if take {
                best_height[lane] = best_height[other];
                best_index[lane] = best_index[other];
                found[lane] = 1u;
            }
        }
        workgroupBarrier();
    }
    if lane == 0u {
        lowest_vertex[n] = best_index[0];
    }
}
