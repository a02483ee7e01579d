//! Objects to grasp: a validated, watertight-checked triangle mesh in the object frame,
//! built-in ([`BUILTIN_OBJECTS`]) or loaded from an OBJ or STL file.

mod builtin;
pub mod family;
mod load;
mod sample;

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{TriMesh, TriMeshFlags};

pub use builtin::{BUILTIN_OBJECTS, BuiltinInfo};
pub use load::{MESH_EXTENSIONS, is_mesh_file};
pub use sample::{PlyFormat, SurfaceSample};

use crate::bridge;
use crate::{Error, Result};

/// Smallest and largest accepted object extent (m): outside this range the mesh is almost
/// certainly in other units (millimetres, say) and `scale` should be given.
pub const MIN_EXTENT: f64 = 0.005;
pub const MAX_EXTENT: f64 = 1.5;
/// Vertices and triangles (vertex indices).
pub type RawMesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Triangles with less area than this (m²) are degenerate and dropped.
const DEGENERATE_AREA: f64 = 1e-12;

/// A rigid object: a triangle mesh in the object frame (metres).
#[derive(Clone)]
pub struct Object {
    name: String,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    mesh: TriMesh,
    watertight: bool,
    warnings: Vec<String>,
}

impl std::fmt::Debug for Object {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Object")
            .field("name", &self.name)
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("watertight", &self.watertight)
            .finish()
    }
}

impl Object {
    /// A built-in object by name (see [`BUILTIN_OBJECTS`]).
    pub fn builtin(name: &str) -> Result<Object> {
        let (vertices, triangles) = builtin::mesh(name).ok_or_else(|| not_builtin(name))?;
        Object::from_triangles(name, vertices, triangles)
    }

    /// A box of side lengths `size` (m) centred on the origin, called `name`.
    pub fn cuboid(name: &str, size: [f64; 3]) -> Result<Object> {
        let (vertices, triangles) = builtin::cuboid(size);
        Object::from_triangles(name, vertices, triangles)
    }

    /// Loads an OBJ or STL mesh (by extension), multiplying coordinates by `scale` (for
    /// meshes in other units, e.g. 0.001 for millimetres).
    pub fn load(path: &Path, scale: f64) -> Result<Object> {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Error::param(
                "scale",
                format!("{scale} must be a positive number"),
            ));
        }
        let (vertices, triangles) = load::read_mesh(path)?;
        let vertices = vertices.into_iter().map(|p| p * scale).collect();
        Object::from_triangles(&path.display().to_string(), vertices, triangles)
    }

    /// A built-in name, or else a path to a mesh file.
    pub fn resolve(spec: &str, scale: f64) -> Result<Object> {
        if BUILTIN_OBJECTS.contains(&spec) {
            if scale != 1.0 {
                return Err(Error::param(
                    "scale",
                    "built-in objects are already in metres",
                ));
            }
            Object::builtin(spec)
        } else if Path::new(spec).extension().is_none() {
            Err(not_builtin(spec))
        } else {
            Object::load(Path::new(spec), scale)
        }
    }

    /// Validates and builds an object from raw triangles. `name` is used in messages.
    ///
    /// Errors: no triangles, non-finite coordinates, indices out of range, nothing left
    /// after dropping degenerate triangles, an extent outside
    /// [`MIN_EXTENT`]..[`MAX_EXTENT`]. Warnings (see [`Object::warnings`]): dropped
    /// degenerate triangles, a mesh that is not watertight (inside/outside, hence the
    /// sign of the distance, is then unreliable), inverted orientation (fixed).
    pub fn from_triangles(
        name: &str,
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Object> {
        if vertices.is_empty() || triangles.is_empty() {
            return Err(Error::mesh(name, "the mesh has no triangles"));
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(Error::mesh(
                name,
                format!(
                    "vertex {} has a non-finite coordinate {:?}",
                    i + 1,
                    vertices[i]
                ),
            ));
        }
        let n = vertices.len() as u32;
        if let Some(t) = triangles.iter().position(|t| t.iter().any(|&i| i >= n)) {
            return Err(Error::mesh(
                name,
                format!(
                    "triangle {} refers to vertex {} but there are only {n}",
                    t + 1,
                    triangles[t].iter().max().unwrap() + 1
                ),
            ));
        }
        let mut warnings = Vec::new();
        let (vertices, triangles) = weld(&vertices, &triangles);
        let before = triangles.len();
        let mut triangles: Vec<[u32; 3]> = triangles
            .into_iter()
            .filter(|t| triangle_area(&vertices, t) > DEGENERATE_AREA)
            .collect();
        if triangles.is_empty() {
            return Err(Error::mesh(
                name,
                "every triangle is degenerate (zero area)",
            ));
        }
        if triangles.len() < before {
            warnings.push(format!(
                "dropped {} degenerate (zero-area) triangles of {before}",
                before - triangles.len()
            ));
        }
        let (lo, hi) = bounds(&vertices);
        let extent = (hi - lo).max();
        if !(MIN_EXTENT..=MAX_EXTENT).contains(&extent) {
            return Err(Error::mesh(
                name,
                format!(
                    "the object is {extent:.4} m across, outside {MIN_EXTENT}..{MAX_EXTENT} m; \
                     is it in metres? (pass a scale, e.g. 0.001 for millimetres)"
                ),
            ));
        }
        let topology = edge_topology(&triangles);
        let watertight =
            topology.boundary == 0 && topology.non_manifold == 0 && topology.misoriented == 0;
        if !watertight {
            warnings.push(format!(
                "not watertight ({} open edges, {} non-manifold edges, {} inconsistently \
                 oriented edges): inside/outside and the signed distance may be wrong",
                topology.boundary, topology.non_manifold, topology.misoriented
            ));
        } else if signed_volume(&vertices, &triangles) < 0.0 {
            for t in &mut triangles {
                t.swap(1, 2);
            }
            warnings.push("triangles were oriented inwards; flipped them".into());
        }
        let parry_vertices = vertices.iter().map(bridge::vec).collect();
        let flags = if watertight {
            TriMeshFlags::ORIENTED
        } else {
            TriMeshFlags::empty()
        };
        let mesh = TriMesh::with_flags(parry_vertices, triangles.clone(), flags)
            .map_err(|e| Error::mesh(name, format!("cannot build the triangle mesh: {e}")))?;
        Ok(Object {
            name: name.to_string(),
            vertices,
            triangles,
            mesh,
            watertight,
            warnings,
        })
    }

    /// The name (built-in name or file path).
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }

    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Whether every edge is shared by exactly two consistently oriented triangles.
    pub fn is_watertight(&self) -> bool {
        self.watertight
    }

    /// What loading found questionable but survivable.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Axis-aligned bounds `(min, max)` in the object frame.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let (lo, hi) = bounds(&self.vertices);
        (lo.into(), hi.into())
    }

    /// Side lengths of the axis-aligned bounding box.
    pub fn extents(&self) -> Vector3<f64> {
        let (lo, hi) = self.bounds();
        hi - lo
    }

    /// Surface area (m²).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| triangle_area(&self.vertices, t))
            .sum()
    }

    /// Enclosed volume (m³; meaningful for watertight meshes).
    pub fn volume(&self) -> f64 {
        signed_volume(&self.vertices, &self.triangles).abs()
    }

    /// Signed distance (m) from `p` (object frame) to the surface: negative inside.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let q = bridge::vec(p);
        let proj = self.mesh.project_local_point(q, false);
        let d = (proj.point - q).length();
        if proj.is_inside { -d } else { d }
    }

    /// Whether `p` (object frame) is inside or on the object.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.mesh
            .project_local_point(bridge::vec(p), false)
            .is_inside
    }

    /// The centre of mass of the solid at uniform density (divergence theorem over the
    /// triangles; meaningful for watertight meshes, the area centroid otherwise).
    pub fn center_of_mass(&self) -> Point3<f64> {
        let mut volume = 0.0;
        let mut moment = Vector3::zeros();
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.vertices[i as usize].coords);
            let v = a.dot(&b.cross(&c)) / 6.0;
            volume += v;
            moment += (a + b + c) * (v / 4.0);
        }
        if self.watertight && volume.abs() > 1e-15 {
            return Point3::from(moment / volume);
        }
        let mut area = 0.0;
        let mut sum = Vector3::zeros();
        for t in &self.triangles {
            let w = triangle_area(&self.vertices, t);
            let [a, b, c] = t.map(|i| self.vertices[i as usize].coords);
            area += w;
            sum += (a + b + c) * (w / 3.0);
        }
        Point3::from(sum / area)
    }

    /// The convex hull of the vertices: points and outward-facing triangles.
    pub fn convex_hull(&self) -> Result<RawMesh> {
        let points: Vec<_> = self.vertices.iter().map(bridge::vec).collect();
        let (v, t) = parry3d_f64::transformation::try_convex_hull(&points)
            .map_err(|e| Error::mesh(&self.name, format!("no convex hull: {e:?}")))?;
        Ok((
            v.into_iter().map(|p| Point3::new(p.x, p.y, p.z)).collect(),
            t,
        ))
    }

    /// The first surface hit by the ray `origin + t·dir` (`dir` a unit vector) with
    /// 0 ≤ t ≤ `max`: the distance `t` and the unit normal of the surface there (its sign
    /// as the mesh gives it; orient it against the ray when that matters).
    pub fn cast_ray(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        use parry3d_f64::query::{Ray, RayCast};
        let ray = Ray::new(bridge::vec(origin), bridge::vector(dir));
        self.mesh
            .cast_local_ray_and_get_normal(&ray, max, false)
            .map(|hit| {
                (
                    hit.time_of_impact,
                    Vector3::new(hit.normal.x, hit.normal.y, hit.normal.z),
                )
            })
    }

    pub(crate) fn trimesh(&self) -> &TriMesh {
        &self.mesh
    }
}

fn not_builtin(name: &str) -> Error {
    Error::mesh(
        name,
        format!(
            "no built-in object of that name (built-ins: {}; a mesh file needs a .obj or .stl \
             extension)",
            BUILTIN_OBJECTS.join(", ")
        ),
    )
}

fn bounds(vertices: &[Point3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in vertices {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo, hi)
}

fn triangle_area(v: &[Point3<f64>], t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| v[i as usize]);
    (b - a).cross(&(c - a)).norm() / 2.0
}

fn signed_volume(v: &[Point3<f64>], tris: &[[u32; 3]]) -> f64 {
    tris.iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| v[i as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// Merges vertices with identical coordinates (STL repeats them per triangle; OBJ may
/// split them by normal or texture coordinate) so that topology can be checked.
fn weld(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> RawMesh {
    let mut index: HashMap<[u64; 3], u32> = HashMap::with_capacity(vertices.len());
    let mut out = Vec::with_capacity(vertices.len());
    // Adding 0.0 turns −0.0 into +0.0 so both weld together.
    let remap: Vec<u32> = vertices
        .iter()
        .map(|p| {
            let key = [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
            *index.entry(key).or_insert_with(|| {
                out.push(*p);
                (out.len() - 1) as u32
            })
        })
        .collect();
    let tris = triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .collect();
    (out, tris)
}

struct EdgeTopology {
    boundary: usize,
    non_manifold: usize,
    misoriented: usize,
}

fn edge_topology(triangles: &[[u32; 3]]) -> EdgeTopology {
    // Per undirected edge: how often it is used in each direction.
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::with_capacity(triangles.len() * 2);
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b { e.0 += 1 } else { e.1 += 1 }
        }
    }
    let mut topo = EdgeTopology {
        boundary: 0,
        non_manifold: 0,
        misoriented: 0,
    };
    for &(f, b) in edges.values() {
        match f + b {
            1 => topo.boundary += 1,
            2 if f != 1 => topo.misoriented += 1,
            2 => {}
            _ => topo.non_manifold += 1,
        }
    }
    topo
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let v = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.0, 0.1, 0.0),
            Point3::new(0.0, 0.0, 0.1),
        ];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        (v, t)
    }

    #[test]
    fn a_closed_tetrahedron_is_watertight() {
        let (v, t) = tetra();
        let o = Object::from_triangles("tetra", v, t).unwrap();
        assert!(o.is_watertight());
        assert!(o.warnings().is_empty(), "{:?}", o.warnings());
        assert!((o.volume() - 0.1f64.powi(3) / 6.0).abs() < 1e-12);
        assert!(o.contains(&Point3::new(0.01, 0.01, 0.01)));
        assert!(!o.contains(&Point3::new(0.1, 0.1, 0.1)));
    }

    #[test]
    fn mass_hull_and_rays() {
        let (v, t) = tetra();
        let o = Object::from_triangles("tetra", v, t).unwrap();
        // The centroid of a tetrahedron is the mean of its vertices.
        assert!((o.center_of_mass() - Point3::new(0.025, 0.025, 0.025)).norm() < 1e-12);
        let (hv, ht) = o.convex_hull().unwrap();
        assert_eq!((hv.len(), ht.len()), (4, 4));
        // A ray from inside along +x leaves through the slanted face x + y + z = 0.1.
        let (toi, n) = o
            .cast_ray(&Point3::new(0.01, 0.01, 0.01), &Vector3::x(), 1.0)
            .unwrap();
        assert!((toi - 0.07).abs() < 1e-12);
        assert!((n.abs() - Vector3::repeat(1.0 / 3f64.sqrt())).norm() < 1e-9);
        assert!(
            o.cast_ray(&Point3::new(0.5, 0.0, 0.0), &Vector3::x(), 1.0)
                .is_none()
        );
    }

    #[test]
    fn inverted_orientation_is_fixed_with_a_warning() {
        let (v, mut t) = tetra();
        for tri in &mut t {
            tri.swap(1, 2);
        }
        let o = Object::from_triangles("tetra", v, t).unwrap();
        assert!(o.warnings().iter().any(|w| w.contains("flipped")));
        assert!(o.signed_distance(&Point3::new(0.01, 0.01, 0.01)) < 0.0);
    }

    #[test]
    fn open_and_degenerate_meshes_warn() {
        let (mut v, mut t) = tetra();
        t.pop();
        v.push(Point3::new(0.05, 0.0, 0.0));
        t.push([0, 1, 4]);
        let o = Object::from_triangles("open", v, t).unwrap();
        assert!(!o.is_watertight());
        assert_eq!(o.warnings().len(), 2, "{:?}", o.warnings());
        assert!(o.warnings()[0].contains("degenerate"));
        assert!(o.warnings()[1].contains("not watertight"));
    }

    #[test]
    fn bad_meshes_are_errors_naming_the_source() {
        let (v, t) = tetra();
        let msg = |r: Result<Object>| r.unwrap_err().to_string();
        assert!(msg(Object::from_triangles("m.obj", vec![], vec![])).starts_with("m.obj: "));
        let mut nan = v.clone();
        nan[2].y = f64::NAN;
        assert!(msg(Object::from_triangles("m.obj", nan, t.clone())).contains("vertex 3"));
        assert!(
            msg(Object::from_triangles("m.obj", v.clone(), vec![[0, 1, 9]])).contains("vertex 10")
        );
        let huge = v.iter().map(|p| p * 1000.0).collect();
        assert!(msg(Object::from_triangles("m.obj", huge, t.clone())).contains("in metres"));
        let flat = vec![v[0], v[1], Point3::new(0.2, 0.0, 0.0)];
        assert!(msg(Object::from_triangles("m.obj", flat, vec![[0, 1, 2]])).contains("degenerate"));
    }

    #[test]
    fn unknown_builtin_lists_the_builtins() {
        let e = Object::builtin("teapot").unwrap_err().to_string();
        assert!(e.contains("box_a") && e.contains("bowl"), "{e}");
    }
}
