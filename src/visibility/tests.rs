use std::sync::atomic::AtomicU32;

use glam::Vec3;

use super::*;

/// Two solid slabs, one above the other (z 0.04-0.06 and 0.01-0.03), over an empty grid.
fn two_slabs() -> GeometryField {
    let grid = GridParams::covering(Vec3::ZERO, Vec3::splat(0.1), 0.005);
    let mut field = GeometryField::new(grid, -10.0);
    let [nx, ny, nz] = grid.dims;
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let p = grid.min() + Vec3::new(x as f32, y as f32, z as f32) * 0.005;
                let inside = (0.02..0.08).contains(&p.x) && (0.02..0.08).contains(&p.y);
                if inside && ((0.04..0.06).contains(&p.z) || (0.01..0.03).contains(&p.z)) {
                    field.values[grid.index(x, y, z)] = 10.0;
                }
            }
        }
    }
    field
}

/// Rays straight down over the slabs' footprint.
fn rays_from_above() -> Vec<GpuRay> {
    (0..40)
        .flat_map(|i| (0..40).map(move |j| (i, j)))
        .map(|(i, j)| {
            let o = Vec3::new(0.022 + i as f32 * 0.0014, 0.022 + j as f32 * 0.0014, 0.3);
            GpuRay::new(o, -Vec3::Z)
        })
        .collect()
}

fn visibility_of(field: &GeometryField, rays: &[GpuRay]) -> VisibilityField {
    let march = MarchSettings::for_voxel(field.grid.voxel_size);
    let acc: Vec<AtomicU32> = (0..field.grid.voxel_count())
        .map(|_| AtomicU32::new(0))
        .collect();
    visibility_cpu(&field.density_grid(), rays, &march, &acc);
    let raw = acc
        .into_iter()
        .map(|a| f32::from_bits(a.into_inner()))
        .collect();
    mask_to_objects(field, march.shift, 0.5, raw)
}

#[test]
fn the_top_surface_is_seen_and_what_lies_under_it_is_not() {
    let field = two_slabs();
    let vis = visibility_of(&field, &rays_from_above());
    let at = |x: f32, y: f32, z: f32| vis.values[field.grid.nearest_index(Vec3::new(x, y, z))];
    assert!(
        at(0.05, 0.05, 0.055) > 0.9,
        "top face {}",
        at(0.05, 0.05, 0.055)
    );
    assert!(
        at(0.05, 0.05, 0.045) < 0.01,
        "inside the upper slab {}",
        at(0.05, 0.05, 0.045)
    );
    assert!(
        at(0.05, 0.05, 0.025) < 1e-3,
        "the lower slab is hidden {}",
        at(0.05, 0.05, 0.025)
    );
    assert_eq!(at(0.05, 0.05, 0.035), NOT_OBJECT, "the gap is no object");
    assert_eq!(at(0.01, 0.01, 0.05), NOT_OBJECT);
    // from the side, the lower slab's flank is seen too
    let side: Vec<GpuRay> = (0..60)
        .map(|k| GpuRay::new(Vec3::new(-0.2, 0.05, 0.011 + k as f32 * 0.0008), Vec3::X))
        .collect();
    let both = visibility_of(&field, &[rays_from_above(), side].concat());
    let flank = both.values[field.grid.nearest_index(Vec3::new(0.02, 0.05, 0.02))];
    assert!(flank > 0.9, "flank {flank}");
    assert!(both.low_count(0.1) < vis.low_count(0.1));
}

#[test]
fn visibility_files_round_trip_and_bad_values_are_refused() {
    let field = two_slabs();
    let vis = visibility_of(&field, &rays_from_above());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("visibility.safetensors");
    save_visibility(&path, &vis).unwrap();
    assert_eq!(load_visibility(&path).unwrap(), vis);
    let mut bad = vis.clone();
    bad.values[3] = 2.0;
    save_visibility(&path, &bad).unwrap();
    let err = load_visibility(&path).unwrap_err().to_string();
    assert!(
        err.contains("visibility.safetensors") && err.contains("visibility:"),
        "{err}"
    );
}
