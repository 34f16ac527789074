// The sample lattice of one ray, shared by every march that skips empty space: sample k lies at
// t0 + (k + 1/2) step for k < count. Empty occupancy cells are jumped over in one loop trip, to
// the first lattice index past the ray's exit from the cell (or the one before it, where
// rounding could put that one on the exit face), so skipping changes no sample: the walk visits
// exactly the occupied samples that testing every lattice index would.
// The importing kernel declares `occupancy: array<u32>` (WGSL functions cannot take storage
// pointers). CPU twin: src/field/lattice.rs. Keep in sync.
#import grid
#import ray
#import occupancy

struct Lattice {
    origin: vec3<f32>,
    t0: f32,
    dir: vec3<f32>,
    step: f32,
    inv_dir: vec3<f32>,
    count: u32,
}

// The lattice over [t0, t1) at `step`, at most `max_samples` long.
fn lattice_over(origin: vec3<f32>, dir: vec3<f32>, t0: f32, t1: f32, step: f32, max_samples: u32) -> Lattice {
    let n = ceil((t1 - t0) / step - 0.5);
    let count = select(0u, u32(min(n, f32(max_samples))), n > 0.0);
    return Lattice(origin, t0, dir, step, 1.0 / dir, count);
}

// The lattice of a ray through the grid's box, within [t_min, t_max).
fn ray_lattice(g: GridParams, origin: vec3<f32>, dir: vec3<f32>, t_min: f32, t_max: f32, step: f32, max_samples: u32) -> Lattice {
    let span = clip_to_box(origin, dir, grid_min(g), grid_max(g));
    return lattice_over(origin, dir, max(span.x, t_min), min(span.y, t_max), step, max_samples);
}

fn lattice_t(l: Lattice, k: u32) -> f32 {
    return l.t0 + (f32(k) + 0.5) * l.step;
}

fn lattice_point(l: Lattice, k: u32) -> vec3<f32> {
    return l.origin + lattice_t(l, k) * l.dir;
}

// The first lattice index after k that may lie outside cell c (which holds sample k): the
// first sample at or past the ray's exit from the cell's box, or the one before it where
// rounding could put that one on the exit face.
fn lattice_after_cell(l: Lattice, o: OccupancyParams, g: GridParams, c: vec3<u32>, k: u32) -> u32 {
    let size = g.voxel_size * f32(1u << o.cell_shift);
    let lo = g.origin + vec3<f32>(c) * size;
    let far = select(lo, lo + vec3<f32>(size), l.dir >= vec3<f32>(0.0));
    let t_axis = (far - l.origin) * l.inv_dir;
    let t_exit = min(min(t_axis.x, t_axis.y), t_axis.z);
    // NaN or a cell behind the sample (rounding at the grid's border): one step
    if (!(t_exit > lattice_t(l, k))) {
        return k + 1u;
    }
    let j = ceil((t_exit - l.t0) / l.step - 0.5); // > k, so >= 1
    let inside = l.t0 + (j - 0.5) * l.step < t_exit - LATTICE_MARGIN * l.step;
    let next = select(j - 1.0, j, inside);
    return max(k + 1u, u32(min(next, f32(l.count))));
}

// The first occupied sample at or after k (count when none). Each empty cell costs one trip.
fn next_occupied(l: Lattice, o: OccupancyParams, g: GridParams, k_from: u32) -> u32 {
    var k = k_from;
    while (k < l.count) {
        let c = occupancy_cell_coords(o, g, lattice_point(l, k));
        if (occupancy[occupancy_cell_index(o, c)] != 0u) {
            break;
        }
        k = lattice_after_cell(l, o, g, c, k);
    }
    return k;
}
