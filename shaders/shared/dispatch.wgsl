// The flat invocation index of a 1D dispatch folded into 2D (see gpu::kernel::workgroups_1d).
fn flat_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}

// The flat workgroup index of a dispatch folded into 2D (the cell lists' indirect dispatches).
fn flat_workgroup(wid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return wid.x + wid.y * groups.x;
}
