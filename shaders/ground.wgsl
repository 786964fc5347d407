// The floor and slip terms of every body at once, against the floor plane found from the people's
// feet: each body's lowest vertex (footing.wgsl's) is on the floor when the foot is planted and
// within ζ of it; E_floor pulls it onto the plane (and pushes any body below it up), E_slip keeps
// it where it was in the frame before. The GPU twin of `src/fit/energy/floor.rs` (`in_contact`,
// `energy`) and `src/fit/energy/slip.rs` (`energy`), operation for operation.
//
// Entry point:
//   ground      one invocation per body: its floor term, and the slip of the pair ending at it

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

// The floor's normal (3) and offset, ζ, ε of the Charbonnier penalty, the penetration factor, the
// floor term's weight and the slip term's.
const CONSTANTS: u32 = 9u;
// Per body: Γ (3), 1 when its foot is planted, 1 when it and the body before it are a pair.
const BODY: u32 = 5u;
// Per body out: the foot's vertex, the floor term's value and dE/dv* (3), the slip term's value
// and its g (3: dE/dV_t[i*] = g, dE/dV_{t−1}[i*] = −g).
const OUT: u32 = 9u;

@group(0) @binding(0) var<uniform> sizes: Sizes;
// skinning.wgsl's posed vertices, [body][vertex][3], each less its body's Γ.
@group(0) @binding(1) var<storage, read> posed: array<real>;
// footing.wgsl's lowest vertex of each body.
@group(0) @binding(2) var<storage, read> lowest_vertex: array<u32>;
@group(0) @binding(3) var<storage, read> constants: array<real>;
@group(0) @binding(4) var<storage, read> body: array<real>;
@group(0) @binding(5) var<storage, read_write> out: array<real>;

// Vertex v of body n, Γ added.
fn vertex(n: u32, v: u32) -> vec3<real> {
    let at = (n * sizes.count + v) * 3u;
    let g = n * BODY;
    return vec3<real>(posed[at] + body[g], posed[at + 1u] + body[g + 1u], posed[at + 2u] + body[g + 2u]);
}

@compute @workgroup_size(64)
fn ground(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = id.x;
    if n >= sizes.bodies {
        return;
    }
    let normal = vec3<real>(constants[0], constants[1], constants[2]);
    let offset = constants[3];
    let zeta = constants[4];
    let epsilon = constants[5];
    let penetration = constants[6];
    let w_floor = constants[7];
    let w_slip = constants[8];
    let v = lowest_vertex[n];
    let foot = vertex(n, v);
    let h = normal.x * foot.x + normal.y * foot.y + normal.z * foot.z + offset;
    let planted = body[n * BODY + 3u] != 0.0;
    let contact = planted && abs(h) < zeta;
    let o = n * OUT;
    out[o] = real(v);
    // E_floor: a planted foot pulled from both sides, anything else below the floor pushed up.
    var factor: real = 0.0;
    if contact {
        factor = 1.0;
    } else if h < 0.0 {
        factor = penetration;
    }
    var floor_value: real = 0.0;
    var d_floor = vec3<real>(0.0);
    if factor != 0.0 {
        let root = sqrt(h * h + epsilon * epsilon);
        d_floor = normal * (factor * w_floor * h / root);
        floor_value = factor * w_floor * (root - epsilon);
    }
    out[o + 1u] = floor_value;
    out[o + 2u] = d_floor.x;
    out[o + 3u] = d_floor.y;
    out[o + 4u] = d_floor.z;
    // E_slip of the pair ending here, when this foot stands on the floor.
    var slip_value: real = 0.0;
    var g = vec3<real>(0.0);
    if contact && body[n * BODY + 4u] != 0.0 {
        let d = foot - vertex(n - 1u, v);
        let root = sqrt(d.x * d.x + d.y * d.y + d.z * d.z + epsilon * epsilon);
        g = d * (w_slip / root);
        slip_value = w_slip * (root - epsilon);
    }
    out[o + 5u] = slip_value;
    out[o + 6u] = g.x;
    out[o + 7u] = g.y;
    out[o + 8u] = g.z;
}
