// Corner runs: a backward (or compositing) walk sums what it adds to a voxel over the run of
// consecutive samples the voxel is a corner of, and adds it once per run. At half-voxel steps a
// voxel is a corner of about 2.7 consecutive samples, so a run replaces that many atomics (or
// loads) with one: the same sums, in another order. A walk holds the last sample's 8 corners as
// two vec4<u32> halves (corners 0-3, 4-7) and their sums in explicit fields, never a private
// array under a dynamic index, which this Mesa does not keep in registers. Rust twin:
// field::kernels::corner_runs. Needs grid.wgsl (Corners).

const NO_VOXEL: u32 = 0xffffffffu;

// Which lanes of `index` (one half of the last sample's corners) are corners of `c` too: those
// carry on into the new sample's runs, the others end here.
fn corners_among(index: vec4<u32>, c: Corners) -> vec4<bool> {
    var hit = vec4<bool>(false);
    for (var k = 0u; k < 8u; k++) {
        hit = hit | (index == vec4<u32>(c.index[k]));
    }
    return hit;
}

// Corners 0-3 and 4-7 of `c` as vec4s.
fn corners_lo(c: Corners) -> vec4<u32> {
    return vec4<u32>(c.index[0], c.index[1], c.index[2], c.index[3]);
}

fn corners_hi(c: Corners) -> vec4<u32> {
    return vec4<u32>(c.index[4], c.index[5], c.index[6], c.index[7]);
}
