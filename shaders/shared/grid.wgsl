// Dense voxel grids: layout and trilinear interpolation, without touching any buffer
// (WGSL functions cannot take storage pointers), so every kernel reads its own bindings.
// CPU twin: src/field/grid.rs. Keep in sync.

// Keep in sync with field::grid::GridParams (32 bytes).
struct GridParams {
    origin: vec3<f32>,   // world position of voxel (0, 0, 0), metres
    voxel_size: f32,     // metres
    dims: vec3<u32>,     // voxels along x, y, z (each >= 2)
    _pad: u32,
}

// The 8 corner indices and weights of a trilinear lookup at world position p.
struct Corners {
    index: array<u32, 8>,
    weight: array<f32, 8>,
}

// Element of channel `ch` (0 density, 1..3 the raw normal) of voxel v in the training kernels'
// geometry field: each voxel's (density, normal xyz) side by side, so that a trilinear corner is
// one vec4 load. Twin: GeometryField::device_element.
fn geometry_element(v: u32, ch: u32) -> u32 {
    return 4u * v + ch;
}

fn voxel_index(g: GridParams, x: u32, y: u32, z: u32) -> u32 {
    return x + g.dims.x * (y + g.dims.y * z);
}

// The voxel whose centre is nearest to p, clamped to the grid. CPU twin:
// GridParams::nearest_index.
fn nearest_voxel(g: GridParams, p: vec3<f32>) -> u32 {
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    // floor(x + 0.5), not round(): WGSL rounds halves to even, Rust away from zero
    let q = clamp(floor((p - g.origin) / g.voxel_size + vec3<f32>(0.5)), vec3<f32>(0.0), top);
    return voxel_index(g, u32(q.x), u32(q.y), u32(q.z));
}

// Points outside the grid clamp to its border.
fn trilinear_corners(g: GridParams, p: vec3<f32>) -> Corners {
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    let q = clamp((p - g.origin) / g.voxel_size, vec3<f32>(0.0), top);
    let i0 = min(vec3<u32>(floor(q)), g.dims - vec3<u32>(2u));
    let f = q - vec3<f32>(i0);
    var c: Corners;
    for (var k = 0u; k < 8u; k++) {
        let bit = vec3<u32>(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u);
        let w3 = select(vec3<f32>(1.0) - f, f, bit == vec3<u32>(1u));
        c.index[k] = voxel_index(g, i0.x + bit.x, i0.y + bit.y, i0.z + bit.z);
        c.weight[k] = w3.x * w3.y * w3.z;
    }
    return c;
}

// d weight[k] / dp of `trilinear_corners` at p, world units (1/m). Zero along an axis where p
// lies outside the grid, since the lookup clamps there.
fn trilinear_weight_gradients(g: GridParams, p: vec3<f32>) -> array<vec3<f32>, 8> {
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    let raw_q = (p - g.origin) / g.voxel_size;
    let q = clamp(raw_q, vec3<f32>(0.0), top);
    let i0 = min(vec3<u32>(floor(q)), g.dims - vec3<u32>(2u));
    let f = q - vec3<f32>(i0);
    let inside = select(vec3<f32>(0.0), vec3<f32>(1.0 / g.voxel_size), raw_q == q);
    var d: array<vec3<f32>, 8>;
    for (var k = 0u; k < 8u; k++) {
        let bit = vec3<u32>(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u);
        let w3 = select(vec3<f32>(1.0) - f, f, bit == vec3<u32>(1u));
        let sign = select(vec3<f32>(-1.0), vec3<f32>(1.0), bit == vec3<u32>(1u));
        d[k] = inside * sign * vec3<f32>(w3.y * w3.z, w3.x * w3.z, w3.x * w3.y);
    }
    return d;
}

// World-space box covered by the grid's voxel centres.
fn grid_min(g: GridParams) -> vec3<f32> {
    return g.origin;
}

fn grid_max(g: GridParams) -> vec3<f32> {
    return g.origin + vec3<f32>(g.dims - vec3<u32>(1u)) * g.voxel_size;
}
