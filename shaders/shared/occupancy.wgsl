// The coarse occupancy grid used for empty-space skipping: one u32 per cell of `cell` x `cell`
// x `cell` voxels, 1 where some voxel the cell's samples interpolate from (plus one voxel of
// margin) has alpha at or above the threshold. CPU twin: field::occupancy.

// Keep in sync with field::occupancy::OccupancyParams (16 bytes).
struct OccupancyParams {
    dims: vec3<u32>,     // cells along x, y, z
    cell_shift: u32,     // log2 of the voxels per cell edge (shifts, not divisions)
}

// The cell holding voxel (x, y, z).
fn occupancy_cell_of_voxel(o: OccupancyParams, voxel: vec3<u32>) -> u32 {
    let c = min(voxel >> vec3<u32>(o.cell_shift), o.dims - vec3<u32>(1u));
    return c.x + o.dims.x * (c.y + o.dims.y * c.z);
}

// The cell coordinates holding world position p (clamped to the grid).
fn occupancy_cell_coords(o: OccupancyParams, g: GridParams, p: vec3<f32>) -> vec3<u32> {
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    let q = clamp((p - g.origin) / g.voxel_size, vec3<f32>(0.0), top);
    return min(vec3<u32>(floor(q)) >> vec3<u32>(o.cell_shift), o.dims - vec3<u32>(1u));
}

fn occupancy_cell_index(o: OccupancyParams, c: vec3<u32>) -> u32 {
    return c.x + o.dims.x * (c.y + o.dims.y * c.z);
}

// The cell holding world position p (clamped to the grid).
fn occupancy_cell(o: OccupancyParams, g: GridParams, p: vec3<f32>) -> u32 {
    return occupancy_cell_index(o, occupancy_cell_coords(o, g, p));
}

// A cell of a cell list (active_cells.wgsl): x | y << 10 | z << 20 (each axis under 1024 cells).
fn pack_cell(c: vec3<u32>) -> u32 {
    return c.x | (c.y << 10u) | (c.z << 20u);
}

fn unpack_cell(packed: u32) -> vec3<u32> {
    return vec3<u32>(packed & 1023u, (packed >> 10u) & 1023u, packed >> 20u);
}

// Voxel l (0 <= l < cell^3, x fastest) of cell c, by shifts.
fn cell_voxel(o: OccupancyParams, c: vec3<u32>, l: u32) -> vec3<u32> {
    let s = o.cell_shift;
    let m = (1u << s) - 1u;
    return (c << vec3<u32>(s)) + vec3<u32>(l & m, (l >> s) & m, l >> (2u * s));
}
