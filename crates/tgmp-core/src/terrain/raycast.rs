//! The ray-cast acceleration structure: one bounding-volume hierarchy over every box, height-field
//! cell, side wall and bottom face of a terrain, so a ray's cost grows with the log of the
//! terrain's size rather than with its number of parts.

use nalgebra::{Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use parry3d_f64::query::details::local_ray_intersection_with_triangle;
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::Cuboid;

use super::shapes::{HeightField, TerrainBox};

/// How a ray that starts inside a solid is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RayMode {
    /// Distance to the first surface the ray crosses, also from inside a solid (where that is
    /// the exit face). This is MuJoCo's `mj_ray`, and what [`super::Terrain::ray_cast`] does.
    #[default]
    Surface,
    /// A ray starting inside (or on) a solid hits at distance 0; otherwise as `Surface`. Height
    /// scans and foothold distances use this, so a point buried in a step reads "on the surface"
    /// rather than the step's far face.
    Solid,
}

/// Growth of every leaf box, metres, so rays grazing an axis-aligned face are never culled by
/// rounding in the bounding-box test.
const LEAF_MARGIN: f64 = 1e-9;

/// One leaf of the hierarchy.
#[derive(Debug, Clone, Copy)]
enum Leaf {
    /// Box `index`.
    Box(u32),
    /// Top cell `(i, j)` of height field `field`: its two triangles.
    Cell { field: u32, i: u32, j: u32 },
    /// Segment `k` of side `side` (0: x min, 1: x max, 2: y min, 3: y max) of a field's walls.
    Wall { field: u32, side: u8, k: u32 },
    /// The flat bottom face of a field.
    Bottom(u32),
    /// The whole solid of a field, answered only in [`RayMode::Solid`] when the ray starts inside.
    Volume(u32),
}

/// The prepared geometry of a terrain for ray queries.
#[derive(Debug, Clone)]
pub(crate) struct RayIndex {
    /// Each box's shape, pose, and whether its rotation is the identity (then a ray is only
    /// translated into its frame).
    cuboids: Vec<(Cuboid, nalgebra::Isometry3<f64>, bool)>,
    leaves: Vec<Leaf>,
    bvh: Bvh,
}

fn loosened(aabb: Aabb) -> Aabb {
    let m = Vector3::repeat(LEAF_MARGIN);
    Aabb::new(aabb.mins - m, aabb.maxs + m)
}

fn aabb_of(points: &[Point3<f64>]) -> Aabb {
    loosened(Aabb::from_points_ref(points))
}

impl RayIndex {
    pub(crate) fn build(boxes: &[TerrainBox], fields: &[HeightField]) -> Self {
        let mut leaves = Vec::new();
        let mut aabbs = Vec::new();
        let cuboids: Vec<_> = boxes
            .iter()
            .map(|b| {
                let iso = b.isometry();
                let aligned = iso.rotation == nalgebra::UnitQuaternion::identity();
                (Cuboid::new(b.half_extents()), iso, aligned)
            })
            .collect();
        for (index, b) in boxes.iter().enumerate() {
            leaves.push(Leaf::Box(index as u32));
            aabbs.push(aabb_of(&b.corners()));
        }
        for (f, field) in fields.iter().enumerate() {
            let field_id = f as u32;
            let (rows, cols) = (field.rows(), field.cols());
            for i in 0..rows - 1 {
                for j in 0..cols - 1 {
                    let corners = [
                        field.vertex(i, j),
                        field.vertex(i + 1, j),
                        field.vertex(i, j + 1),
                        field.vertex(i + 1, j + 1),
                    ];
                    leaves.push(Leaf::Cell {
                        field: field_id,
                        i: i as u32,
                        j: j as u32,
                    });
                    aabbs.push(aabb_of(&corners));
                }
            }
            for side in 0..4u8 {
                let segments = if side < 2 { cols - 1 } else { rows - 1 };
                for k in 0..segments {
                    let [a, b, c, d] = wall_quad(field, side, k);
                    leaves.push(Leaf::Wall {
                        field: field_id,
                        side,
                        k: k as u32,
                    });
                    aabbs.push(aabb_of(&[a, b, c, d]));
                }
            }
            let bottom = bottom_quad(field);
            leaves.push(Leaf::Bottom(field_id));
            aabbs.push(aabb_of(&bottom));
            let mut volume = bottom.to_vec();
            volume.push(Point3::new(bottom[0].x, bottom[0].y, field.z_max()));
            volume.push(Point3::new(bottom[2].x, bottom[2].y, field.z_max()));
            leaves.push(Leaf::Volume(field_id));
            aabbs.push(aabb_of(&volume));
        }
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        Self {
            cuboids,
            leaves,
            bvh,
        }
    }

    /// Distance along the unit direction `dir` to the first hit within `max_distance`.
    pub(crate) fn cast(
        &self,
        fields: &[HeightField],
        origin: Point3<f64>,
        dir: Vector3<f64>,
        max_distance: f64,
        mode: RayMode,
    ) -> Option<f64> {
        let ray = Ray::new(origin, dir);
        let solid = mode == RayMode::Solid;
        self.bvh
            .cast_ray(&ray, max_distance, |leaf, best| {
                self.cast_leaf(fields, leaf, &ray, best, solid)
            })
            .map(|(_, toi)| toi)
    }

    fn cast_leaf(
        &self,
        fields: &[HeightField],
        leaf: u32,
        ray: &Ray,
        max_toi: f64,
        solid: bool,
    ) -> Option<f64> {
        match self.leaves[leaf as usize] {
            Leaf::Box(index) => {
                let (cuboid, iso, aligned) = &self.cuboids[index as usize];
                let local = if *aligned {
                    ray.translate_by(-iso.translation.vector)
                } else {
                    ray.inverse_transform_by(iso)
                };
                cuboid.cast_local_ray(&local, max_toi, solid)
            }
            Leaf::Cell { field, i, j } => {
                let f = &fields[field as usize];
                let (i, j) = (i as usize, j as usize);
                let v00 = f.vertex(i, j);
                let v11 = f.vertex(i + 1, j + 1);
                let first = triangle(&v00, &v11, &f.vertex(i + 1, j), ray, max_toi);
                let second = triangle(&v00, &v11, &f.vertex(i, j + 1), ray, max_toi);
                nearest(first, second)
            }
            Leaf::Wall { field, side, k } => {
                let [a, b, c, d] = wall_quad(&fields[field as usize], side, k as usize);
                nearest(
                    triangle(&a, &b, &c, ray, max_toi),
                    triangle(&a, &c, &d, ray, max_toi),
                )
            }
            Leaf::Bottom(field) => {
                let [a, b, c, d] = bottom_quad(&fields[field as usize]);
                nearest(
                    triangle(&a, &b, &c, ray, max_toi),
                    triangle(&a, &c, &d, ray, max_toi),
                )
            }
            Leaf::Volume(field) => {
                (solid && fields[field as usize].contains(&ray.origin)).then_some(0.0)
            }
        }
    }
}

fn nearest(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn triangle(
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
    ray: &Ray,
    max_toi: f64,
) -> Option<f64> {
    let (hit, _) = local_ray_intersection_with_triangle(a, b, c, ray)?;
    (hit.time_of_impact <= max_toi).then_some(hit.time_of_impact)
}

/// Corners of wall segment `k` on `side`: bottom k, bottom k+1, top k+1, top k.
fn wall_quad(field: &HeightField, side: u8, k: usize) -> [Point3<f64>; 4] {
    let (rows, cols) = (field.rows(), field.cols());
    let (p, q) = match side {
        0 => (field.vertex(0, k), field.vertex(0, k + 1)),
        1 => (field.vertex(rows - 1, k), field.vertex(rows - 1, k + 1)),
        2 => (field.vertex(k, 0), field.vertex(k + 1, 0)),
        _ => (field.vertex(k, cols - 1), field.vertex(k + 1, cols - 1)),
    };
    let zb = field.z_bottom();
    [Point3::new(p.x, p.y, zb), Point3::new(q.x, q.y, zb), q, p]
}

/// Corners of the bottom face, counter-clockwise.
fn bottom_quad(field: &HeightField) -> [Point3<f64>; 4] {
    let (x0, x1) = (field.x_at(0), field.x_at(field.rows() - 1));
    let (y0, y1) = (field.y_at(0), field.y_at(field.cols() - 1));
    let z = field.z_bottom();
    [
        Point3::new(x0, y0, z),
        Point3::new(x1, y0, z),
        Point3::new(x1, y1, z),
        Point3::new(x0, y1, z),
    ]
}
