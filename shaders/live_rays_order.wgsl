// The second pass that orders a batch for the geometry step (see live_rays.wgsl): each ray's
// place is its bucket's start (the sizes of the buckets before it, summed by every workgroup
// from the first pass's counts) plus its rank inside the bucket, taken by an atomic, so the
// order inside a bucket is arbitrary. One invocation per ray. CPU twin:
// field::live_rays::live_rays_cpu.
#import dispatch
#import grid
#import occupancy
#import train_batch

@group(0) @binding(0) var<uniform> params: GeometryParams;
@group(0) @binding(1) var<storage, read> samples: array<u32>;
@group(0) @binding(2) var<storage, read> buckets: array<u32, RAY_BUCKETS>;
// rays placed per bucket so far; cleared before each step
@group(0) @binding(3) var<storage, read_write> placed: array<atomic<u32>, RAY_BUCKETS>;
@group(0) @binding(4) var<storage, read_write> order: array<u32>;

var<workgroup> starts: array<u32, RAY_BUCKETS>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    // 256 additions per workgroup: cheaper than a third pass and its barrier
    if (lane == 0u) {
        var sum = 0u;
        for (var b = 0u; b < RAY_BUCKETS; b++) {
            starts[b] = sum;
            sum += buckets[b];
        }
    }
    workgroupBarrier();
    let i = flat_index(gid, groups);
    if (i >= params.n_rays) {
        return;
    }
    let b = ray_bucket(samples[i]);
    order[starts[b] + atomicAdd(&placed[b], 1u)] = i;
}
