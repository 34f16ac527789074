//! A triangle mesh of a field's surface: naive surface nets (Gibson's dual of marching cubes)
//! on the voxel samples of a scalar grid. Every grid cell whose eight corners straddle the
//! level gets one vertex, the mean of the level's crossings on its edges (linear along each
//! edge); every grid edge that crosses the level gets one quad joining the four cells around
//! it, wound counter-clockwise seen from outside (from the side below the level). Unlike
//! marching cubes it needs no case table and gives a watertight mesh wherever the level set
//! is closed inside the grid. CPU only: it runs once per exported object, not per step.

use glam::{UVec3, Vec3};

use super::grid::GridParams;

/// An indexed triangle mesh in metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// The mesh with every vertex mapped by `f` (a rigid motion keeps the winding).
    pub fn mapped(mut self, f: impl Fn(Vec3) -> Vec3) -> Self {
        for p in &mut self.positions {
            *p = f(*p);
        }
        self
    }

    /// Wavefront OBJ text: one `v` line per vertex, one `f` line per triangle (1-based).
    pub fn to_obj(&self, comment: &str) -> String {
        let mut out = String::new();
        for line in comment.lines() {
            out += &format!("# {line}\n");
        }
        for p in &self.positions {
            out += &format!("v {:.6} {:.6} {:.6}\n", p.x, p.y, p.z);
        }
        for t in &self.triangles {
            out += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        out
    }
}

/// The surface where `values` (one per voxel of `grid`, x fastest) crosses `level`; inside is
/// `value >= level`. Only cells within the voxel box `lo..=hi` are visited (a bound on where
/// the surface can be, for speed).
pub fn surface_nets(
    grid: &GridParams,
    values: &[f32],
    level: f32,
    lo: UVec3,
    hi: UVec3,
) -> TriangleMesh {
    let dims = UVec3::from(grid.dims);
    let hi = hi.min(dims - UVec3::ONE);
    let at = |p: UVec3| values[grid.index(p.x, p.y, p.z)] - level;
    let inside = |p: UVec3| at(p) >= 0.0;
    // one vertex per straddling cell, keyed by its lowest corner
    let cells = dims - UVec3::ONE;
    let cell_index = |c: UVec3| (c.x + cells.x * (c.y + cells.y * c.z)) as usize;
    let mut vertex_of = std::collections::HashMap::new();
    let mut mesh = TriangleMesh::default();
    let corners: [UVec3; 8] =
        std::array::from_fn(|k| UVec3::new(k as u32 & 1, (k as u32 >> 1) & 1, (k as u32 >> 2) & 1));
    for z in lo.z..hi.z {
        for y in lo.y..hi.y {
            for x in lo.x..hi.x {
                let c = UVec3::new(x, y, z);
                let f: [f32; 8] = corners.map(|o| at(c + o));
                let count = f.iter().filter(|&&v| v >= 0.0).count();
                if count == 0 || count == 8 {
                    continue;
                }
                // the crossings on the cell's 12 edges: corner pairs that differ in one bit
                let (mut sum, mut n) = (Vec3::ZERO, 0.0);
                for a in 0..8 {
                    for bit in [1, 2, 4] {
                        let b = a | bit;
                        if b == a || (f[a] >= 0.0) == (f[b] >= 0.0) {
                            continue;
                        }
                        let t = f[a] / (f[a] - f[b]);
                        sum += corners[a].as_vec3().lerp(corners[b].as_vec3(), t);
                        n += 1.0;
                    }
                }
                let local = sum / n;
                vertex_of.insert(cell_index(c), mesh.positions.len() as u32);
                mesh.positions
                    .push(grid.min() + (c.as_vec3() + local) * grid.voxel_size);
            }
        }
    }
    // one quad per crossing edge whose four cells are all visited
    for z in lo.z..=hi.z {
        for y in lo.y..=hi.y {
            for x in lo.x..=hi.x {
                let p = UVec3::new(x, y, z);
                for axis in 0..3 {
                    let step = UVec3::AXES[axis];
                    let q = p + step;
                    if q.cmpgt(hi).any() || inside(p) == inside(q) {
                        continue;
                    }
                    let (u, v) = (UVec3::AXES[(axis + 1) % 3], UVec3::AXES[(axis + 2) % 3]);
                    if (p.cmplt(lo + u + v) & (u + v).cmpeq(UVec3::ONE)).any() {
                        continue;
                    }
                    // counter-clockwise about +axis: (-u,-v), (0,-v), (0,0), (-u,0)
                    let ring = [p - u - v, p - v, p, p - u];
                    let Some(ids) = ring
                        .iter()
                        .map(|&c| vertex_of.get(&cell_index(c)).copied())
                        .collect::<Option<Vec<u32>>>()
                    else {
                        continue;
                    };
                    // outward is from inside to outside: +axis when p is the inside end
                    let [a, b, c, d] = [ids[0], ids[1], ids[2], ids[3]];
                    if inside(p) {
                        mesh.triangles.push([a, b, c]);
                        mesh.triangles.push([a, c, d]);
                    } else {
                        mesh.triangles.push([a, c, b]);
                        mesh.triangles.push([a, d, c]);
                    }
                }
            }
        }
    }
    mesh
}

/// Checks of a mesh's shape, for the tests of what makes meshes.
#[cfg(test)]
impl TriangleMesh {
    /// Every edge in exactly two triangles, once each way.
    pub(crate) fn is_closed(&self) -> bool {
        let mut edges = std::collections::HashMap::<(u32, u32), u32>::new();
        for t in &self.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        edges
            .iter()
            .all(|(&(a, b), &n)| n == 1 && edges.get(&(b, a)) == Some(&1))
    }

    /// The enclosed volume, positive when the triangles wind counter-clockwise seen from
    /// outside.
    pub(crate) fn signed_volume(&self) -> f32 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(radius: f32) -> (GridParams, Vec<f32>) {
        let n = 24u32;
        let voxel = 0.01;
        let grid = GridParams {
            origin: [-0.115; 3],
            voxel_size: voxel,
            dims: [n; 3],
            _pad: 0,
        };
        let mut values = vec![0.0; grid.voxel_count()];
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let p = grid.min() + UVec3::new(x, y, z).as_vec3() * voxel;
                    // a density that falls through 0 at the sphere
                    values[grid.index(x, y, z)] = radius - p.length();
                }
            }
        }
        (grid, values)
    }

    #[test]
    fn a_sphere_gives_a_closed_outward_mesh_on_its_radius() {
        let radius = 0.07;
        let (grid, values) = sphere(radius);
        let mesh = surface_nets(&grid, &values, 0.0, UVec3::ZERO, UVec3::splat(23));
        assert!(
            mesh.triangles.len() > 500,
            "{} triangles",
            mesh.triangles.len()
        );
        for p in &mesh.positions {
            assert!(
                (p.length() - radius).abs() < 0.5 * grid.voxel_size,
                "a vertex {:.4} m from the centre",
                p.length()
            );
        }
        assert!(mesh.is_closed());
        // outward: the signed volume is the sphere's (a mesh inside out would be negative)
        let volume = mesh.signed_volume();
        let truth = 4.0 / 3.0 * std::f32::consts::PI * radius.powi(3);
        assert!(
            (volume / truth - 1.0).abs() < 0.05,
            "volume {volume} against {truth}"
        );
    }

    #[test]
    fn nothing_outside_the_box_and_an_empty_field_gives_no_mesh() {
        let (grid, values) = sphere(0.07);
        // a box that holds only the +x half of the sphere's cells
        let half = surface_nets(&grid, &values, 0.0, UVec3::new(12, 0, 0), UVec3::splat(23));
        assert!(!half.triangles.is_empty());
        assert!(
            half.positions.iter().all(|p| p.x > 0.0),
            "vertices at x > 0 only"
        );
        let empty = surface_nets(
            &grid,
            &vec![-1.0; values.len()],
            0.0,
            UVec3::ZERO,
            UVec3::splat(23),
        );
        assert_eq!(empty, TriangleMesh::default());
        let obj = half.to_obj("a test\nin metres");
        assert!(obj.starts_with("# a test\n# in metres\nv "));
        assert_eq!(
            obj.lines().filter(|l| l.starts_with("f ")).count(),
            half.triangles.len()
        );
    }
}
