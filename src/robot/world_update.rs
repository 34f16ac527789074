//! The simulated world after a pick and place: the ground-truth object between the fingers
//! moves rigidly by the displacement, and so does everything resting on it (transitively);
//! nothing else moves.

use glam::{Mat4, Vec3};

use super::NothingHeld;
use crate::world::Scene;
use crate::world::scene::surface_samples;

/// Indices of the objects that move when the hand closes at `grasp_centre` (world): the
/// object whose surface comes nearest (within `max_distance_m` or with the centre inside its
/// box, else the scene disagrees with the run) and those resting on it.
pub fn moved_objects(
    scene: &Scene,
    grasp_centre: Vec3,
    max_distance_m: f32,
) -> Result<Vec<usize>, NothingHeld> {
    let nearest = scene
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let d = surface_samples(&o.mesh, 0.005)
                .iter()
                .map(|p| p.distance(grasp_centre))
                .fold(f32::INFINITY, f32::min);
            (i, d)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1));
    // a side grasp across a wide object puts the TCP on its axis, farther than
    // `max_distance_m` from every surface but inside its box
    let inside = |i: usize| {
        let o = &scene.objects[i];
        grasp_centre.cmpge(o.bbox_min).all() && grasp_centre.cmple(o.bbox_max).all()
    };
    let Some((grasped, d)) = nearest.filter(|n| n.1 <= max_distance_m || inside(n.0)) else {
        return Err(NothingHeld {
            grasp_centre,
            max_distance_m,
            nearest_m: nearest.map(|n| n.1),
        });
    };
    let _ = d;
    let touching = scene.touching_pairs();
    let mut moved = vec![grasped];
    let mut i = 0;
    while i < moved.len() {
        let base = moved[i];
        for &(a, b) in &touching {
            let other = if a == base {
                b
            } else if b == base {
                a
            } else {
                continue;
            };
            // higher than the carrier's bottom by more than 2 mm (a bowl's 4 mm floor carries
            // the cube in it; two objects side by side on the table both start at z = 0)
            let rests = scene.objects[other].bbox_min.z > scene.objects[base].bbox_min.z + 0.002;
            if rests && !moved.contains(&other) {
                moved.push(other);
            }
        }
        i += 1;
    }
    Ok(moved)
}

/// Moves `objects` of `scene` by `d` (meshes, boxes, poses).
pub fn apply_displacement(scene: &mut Scene, objects: &[usize], d: Vec3) {
    for &i in objects {
        let o = &mut scene.objects[i];
        o.mesh.positions.iter_mut().for_each(|p| *p += d);
        o.bbox_min += d;
        o.bbox_max += d;
        o.world_from_object = Mat4::from_translation(d) * o.world_from_object;
        for (k, v) in o.spec.position.iter_mut().enumerate() {
            *v += d[k];
        }
    }
}
