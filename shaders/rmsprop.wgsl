// One step of RMSprop with momentum (PyTorch's formulation) over the whole state vector: the GPU
// twin of `src/fit/optimize/rmsprop.rs` (`RmsProp::step`), operation for operation. The running
// mean of squared gradients and the momentum stay on the device from one step to the next.
//
// Entry point:
//   step        one invocation per variable

// The float type of every value: f32, or f64 where the adapter has it (`src/gpu/precision.rs`
// swaps this line).
alias real = f32;

struct Sizes {
    // Variables in the state vector.
    len: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> sizes: Sizes;
// α (the squares' decay), the momentum, and this step's learning rate.
@group(0) @binding(1) var<storage, read> constants: array<real>;
@group(0) @binding(2) var<storage, read> grad: array<real>;
@group(0) @binding(3) var<storage, read_write> x: array<real>;
@group(0) @binding(4) var<storage, read_write> square: array<real>;
@group(0) @binding(5) var<storage, read_write> velocity: array<real>;

@compute @workgroup_size(64)
fn step(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= sizes.len {
        return;
    }
    let alpha = constants[0];
    let momentum = constants[1];
    let learning_rate = constants[2];
    let g = grad[i];
    let s = alpha * square[i] + (1.0 - alpha) * g * g;
    square[i] = s;
    let v = momentum * velocity[i] + g / (sqrt(s) + 1e-8);
    velocity[i] = v;
    x[i] = x[i] - learning_rate * v;
}
