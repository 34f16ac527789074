// Action sweep (paper Eq. 4): the value of moving one leaf by (dx, dy, 0), rendered from a
// scoring view. One invocation per pixel of a work item (an action seen from one view, on the
// screen rectangles of the moving boxes before and after the move, as two items, the second
// skipping the first's pixels; elsewhere the image is the unmoved scene's). Along the pixel's ray, per coarse-cell step:
//   static part: the cell's density, without the owner's share when the owner moves (the
//                leaf, or a leaf resting on it: its group);
//   moved part:  the owner's share of the cell at x - d when the owner moves;
//   value += T * alpha * (1 - U~), U~ the density-weighted visibility of the two parts.
// mode 0 writes the value (the unmoved scene, leaf = none); mode 1 writes value - base.
// CPU twin: action::sweep::sweep_cpu.
#import dispatch
#import grid
#import ray

// Keep in sync with action::sweep::SweepParams (64 bytes).
struct SweepParams {
    grid: GridParams,    // coarse cells
    n_items: u32,
    n_pixels: u32,       // work pixels in this dispatch
    step: f32,           // metres between samples
    t_stop: f32,
    view_w: u32,
    view_h: u32,
    mode: u32,           // 0: base images, 1: differences to the base
    words: u32,          // u32 words per leaf in `groups`
}

// Keep in sync with action::scene::Cell (32 bytes).
struct Cell {
    sigma_a: f32,
    u_a: f32,
    sigma_b: f32,
    u_b: f32,
    sigma_rest: f32,
    u_rest: f32,
    owner_a: u32,
    owner_b: u32,
}

// Keep in sync with action::sweep::GpuView (80 bytes).
struct View {
    world_from_camera: mat4x4<f32>,
    fl_x: f32,
    fl_y: f32,
    cx: f32,
    cy: f32,
}

// Keep in sync with action::sweep::WorkItem (80 bytes).
struct Item {
    offset: u32,         // first work pixel of the item
    view: u32,
    leaf: u32,           // 0xffffffff: none
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    skip_x0: u32,        // pixels in this rectangle belong to another item: value 0
    skip_y0: u32,
    skip_w: u32,
    skip_h: u32,
    _pad0: u32,
    lo: vec3<f32>,       // rays are marched inside this box only: all density lies in it
    dx: f32,
    hi: vec3<f32>,
    dy: f32,
}

@group(0) @binding(0) var<uniform> params: SweepParams;
@group(0) @binding(1) var<storage, read> cells: array<Cell>;
@group(0) @binding(2) var<storage, read> views: array<View>;
@group(0) @binding(3) var<storage, read> items: array<Item>;
@group(0) @binding(4) var<storage, read> base: array<f32>;        // per view pixel (mode 1)
@group(0) @binding(5) var<storage, read_write> out: array<f32>;   // per work pixel
@group(0) @binding(6) var<storage, read> groups: array<u32>;      // per leaf: bitset of the leaves that move with it

// Whether moving leaf k carries the voxels of `owner` (CPU twin: action::sweep::moves).
fn moves(k: u32, owner: u32) -> bool {
    if (owner == 0xffffffffu || k == 0xffffffffu || owner >= 32u * params.words) {
        return false;
    }
    return ((groups[k * params.words + owner / 32u] >> (owner % 32u)) & 1u) == 1u;
}

fn inside(g: GridParams, p: vec3<f32>) -> bool {
    let q = (p - g.origin) / g.voxel_size + vec3<f32>(0.5);
    return all(q >= vec3<f32>(0.0)) && all(q < vec3<f32>(g.dims));
}

// The last item whose offset is <= i (items sorted by offset).
fn find_item(i: u32) -> u32 {
    var lo = 0u;
    var hi = params.n_items;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (items[mid].offset <= i) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return lo;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = flat_index(gid, groups);
    if (i >= params.n_pixels) {
        return;
    }
    let item = items[find_item(i)];
    let local = i - item.offset;
    let px = item.x0 + local % item.w;
    let py = item.y0 + local / item.w;
    let skip = px >= item.skip_x0 && px < item.skip_x0 + item.skip_w
        && py >= item.skip_y0 && py < item.skip_y0 + item.skip_h;
    if (skip) {
        out[i] = 0.0;
        return;
    }
    let view = views[item.view];
    let d_cam = vec3<f32>((f32(px) + 0.5 - view.cx) / view.fl_x, -(f32(py) + 0.5 - view.cy) / view.fl_y, -1.0);
    let origin = view.world_from_camera[3].xyz;
    let dir = normalize((view.world_from_camera * vec4<f32>(d_cam, 0.0)).xyz);
    let g = params.grid;
    // samples sit at t_grid + (k + 0.5) step whatever the clip box, so clipping to the box
    // that holds all density skips empty samples without moving the others
    let t_grid = max(clip_to_box(origin, dir, grid_min(g), grid_max(g)).x, 0.0);
    let span = clip_to_box(origin, dir, max(grid_min(g), item.lo), min(grid_max(g), item.hi));
    let shift = vec3<f32>(item.dx, item.dy, 0.0);
    var transmittance = 1.0;
    var value = 0.0;
    var k = max(floor((max(span.x, 0.0) - t_grid) / params.step), 0.0);
    loop {
        let t = t_grid + (k + 0.5) * params.step;
        if (t >= span.y) {
            break;
        }
        let x = origin + t * dir;
        let c = cells[nearest_voxel(g, x)];
        let move_a = moves(item.leaf, c.owner_a);
        let move_b = moves(item.leaf, c.owner_b);
        var sigma_s = c.sigma_rest;
        var unseen_s = c.sigma_rest * (1.0 - c.u_rest);
        if (!move_a) {
            sigma_s += c.sigma_a;
            unseen_s += c.sigma_a * (1.0 - c.u_a);
        }
        if (!move_b) {
            sigma_s += c.sigma_b;
            unseen_s += c.sigma_b * (1.0 - c.u_b);
        }
        var sigma_m = 0.0;
        var unseen_m = 0.0;
        let y = x - shift;
        if (item.leaf != 0xffffffffu && inside(g, y)) {
            let m = cells[nearest_voxel(g, y)];
            if (moves(item.leaf, m.owner_a)) {
                sigma_m += m.sigma_a;
                unseen_m += m.sigma_a * (1.0 - m.u_a);
            }
            if (moves(item.leaf, m.owner_b)) {
                sigma_m += m.sigma_b;
                unseen_m += m.sigma_b * (1.0 - m.u_b);
            }
        }
        let sigma = sigma_s + sigma_m;
        if (sigma > 0.0) {
            let alpha = 1.0 - exp(-sigma * params.step);
            value += transmittance * alpha * ((unseen_s + unseen_m) / sigma);
            transmittance *= 1.0 - alpha;
        }
        k += 1.0;
        if (transmittance < params.t_stop) {
            break;
        }
    }
    if (params.mode == 0u) {
        out[i] = value;
    } else {
        out[i] = value - base[item.view * params.view_w * params.view_h + py * params.view_w + px];
    }
}
