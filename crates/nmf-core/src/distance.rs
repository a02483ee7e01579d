//! Signed distance to an object: exact ([`Object::signed_distance`], parry3d) and a
//! precomputed grid with trilinear lookup ([`SdfGrid`]) for the fast checks.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Error, Object, Result};

/// Largest grid accepted (nodes); beyond it the spacing is almost certainly a mistake.
const MAX_NODES: usize = 64_000_000;

/// How an [`SdfGrid`] is laid out: node spacing and the margin around the object (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GridSpec {
    /// Spacing (m) of the precomputed signed-distance grid used by the fast collision
    /// check. The fast check pads every sphere by the grid's error bound (√3/2 · spacing =
    /// 3.5 mm at 4 mm), so a finer grid is less pessimistic and slower to build.
    pub resolution: f64,
    /// Margin (m) by which the grid extends past the object's bounding box on every side.
    pub padding: f64,
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec {
            resolution: 0.004,
            padding: 0.05,
        }
    }
}

/// The exact signed distance of an object sampled on a regular grid in the object frame,
/// read back by trilinear interpolation.
///
/// Because the signed distance is 1-Lipschitz, the trilinear interpolant is within
/// [`SdfGrid::error_bound`] = (√3/2)·spacing of the exact value everywhere in the grid
/// (Σ wᵢ‖p − cᵢ‖ ≤ √(Σ wᵢ‖p − cᵢ‖²) ≤ √3·h/2 over a cell's corners). Outside the grid the
/// distance to the object's bounding box is used, which never exceeds the exact
/// distance. [`SdfGrid::lower_bound`] combines the two into a value that is never above
/// the exact signed distance: the basis of the conservative fast checks.
#[derive(Clone, Debug)]
pub struct SdfGrid {
    origin: Point3<f64>,
    spacing: f64,
    inv_spacing: f64,
    dims: [usize; 3],
    /// Index of the last node per axis, as a float for the bounds test.
    last_node: [f64; 3],
    values: Vec<f32>,
    object_lo: Point3<f64>,
    object_hi: Point3<f64>,
    error_bound: f64,
}

impl SdfGrid {
    /// Samples `object`'s exact signed distance every `spacing` metres over its bounding
    /// box grown by `padding` on every side (in parallel; the result does not depend on
    /// the number of threads).
    pub fn build(object: &Object, spacing: f64, padding: f64) -> Result<SdfGrid> {
        SdfGrid::with_spec(
            object,
            &GridSpec {
                resolution: spacing,
                padding,
            },
        )
    }

    /// [`SdfGrid::build`] with the spacing and padding of `spec`.
    pub fn with_spec(object: &Object, spec: &GridSpec) -> Result<SdfGrid> {
        let (spacing, padding) = (spec.resolution, spec.padding);
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(Error::param(
                "sdf resolution",
                format!("{spacing} must be > 0"),
            ));
        }
        if !(padding.is_finite() && padding >= 0.0) {
            return Err(Error::param(
                "sdf padding",
                format!("{padding} must be >= 0"),
            ));
        }
        let (lo, hi) = object.bounds();
        let origin = lo - Vector3::repeat(padding);
        let size = hi - lo + Vector3::repeat(2.0 * padding);
        let dims = [0, 1, 2].map(|k| (size[k] / spacing).ceil() as usize + 1);
        let nodes = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d));
        if nodes.is_none_or(|n| n > MAX_NODES) {
            return Err(Error::param(
                "sdf resolution",
                format!(
                    "{spacing} m gives a {}×{}×{} grid for {}, more than {MAX_NODES} nodes",
                    dims[0],
                    dims[1],
                    dims[2],
                    object.name()
                ),
            ));
        }
        let layer = dims[0] * dims[1];
        let mut values = vec![0f32; layer * dims[2]];
        values
            .par_chunks_mut(dims[0])
            .enumerate()
            .for_each(|(row, out)| {
                let (j, k) = (row % dims[1], row / dims[1]);
                for (i, v) in out.iter_mut().enumerate() {
                    let p = origin + Vector3::new(i as f64, j as f64, k as f64) * spacing;
                    *v = object.signed_distance(&p) as f32;
                }
            });
        // f32 storage rounds by at most half an ulp of the largest |value| (< 1e-7 m
        // for grids under 1 m); 1e-6 m covers it with room.
        let error_bound = 3f64.sqrt() / 2.0 * spacing + 1e-6;
        Ok(SdfGrid {
            origin,
            spacing,
            inv_spacing: 1.0 / spacing,
            dims,
            last_node: dims.map(|d| (d - 1) as f64),
            values,
            object_lo: lo,
            object_hi: hi,
            error_bound,
        })
    }

    /// Grid spacing (m).
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// Nodes along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The region covered by the grid, `(min, max)` in the object frame.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let last = Vector3::new(
            (self.dims[0] - 1) as f64,
            (self.dims[1] - 1) as f64,
            (self.dims[2] - 1) as f64,
        ) * self.spacing;
        (self.origin, self.origin + last)
    }

    /// The largest difference between [`SdfGrid::distance`] and the exact signed
    /// distance inside the grid.
    pub fn error_bound(&self) -> f64 {
        self.error_bound
    }

    /// Approximate signed distance at `p` (object frame): trilinear inside the grid, the
    /// distance to the object's bounding box outside it.
    #[inline]
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.lookup(p).unwrap_or_else(|| self.box_distance(p))
    }

    /// A value never above the exact signed distance at `p`.
    #[inline]
    pub fn lower_bound(&self, p: &Point3<f64>) -> f64 {
        match self.lookup(p) {
            Some(d) => d - self.error_bound,
            None => self.box_distance(p),
        }
    }

    /// Whether the exact signed distance at `p` is certainly above `radius`, i.e. a
    /// ball of that radius about `p` is free. Tries the object's bounding box first (no
    /// grid access, no square root), which settles most far-away queries.
    #[inline]
    pub fn is_clear(&self, p: &Point3<f64>, radius: f64) -> bool {
        self.box_clear(p, radius) || self.lower_bound(p) > radius
    }

    /// How far `p` (object frame) lies outside the object's bounding box along each axis
    /// (0 within its extent there): its distance to the box is this vector's norm.
    #[inline]
    fn box_offset(&self, p: &Point3<f64>) -> Vector3<f64> {
        (self.object_lo - p)
            .sup(&(p - self.object_hi))
            .sup(&Vector3::zeros())
    }

    /// Whether a ball of `radius` about `p` (object frame) stays outside the object's
    /// bounding box: the first, cheap half of [`SdfGrid::is_clear`].
    #[inline]
    pub fn box_clear(&self, p: &Point3<f64>, radius: f64) -> bool {
        let d = self.box_offset(p);
        d.norm_squared() > radius * radius
    }

    #[inline]
    fn lookup(&self, p: &Point3<f64>) -> Option<f64> {
        // Written out per axis with one slice bound check: this is the inner loop of
        // every fast collision check (see benches/collision.rs).
        let fx = (p.x - self.origin.x) * self.inv_spacing;
        let fy = (p.y - self.origin.y) * self.inv_spacing;
        let fz = (p.z - self.origin.z) * self.inv_spacing;
        // Comparisons with NaN are false, so a NaN coordinate is rejected here too.
        let inside = fx >= 0.0
            && fy >= 0.0
            && fz >= 0.0
            && fx <= self.last_node[0]
            && fy <= self.last_node[1]
            && fz <= self.last_node[2];
        if !inside {
            return None;
        }
        let [nx, ny, nz] = self.dims;
        // Non-negative, so truncation is floor; the last node belongs to the last cell.
        // Through i32 because float → i32 is one instruction and float → usize several
        // (axes have far fewer than 2³¹ nodes).
        let ix = (fx as i32 as usize).min(nx - 2);
        let iy = (fy as i32 as usize).min(ny - 2);
        let iz = (fz as i32 as usize).min(nz - 2);
        let (tx, ty, tz) = (fx - ix as f64, fy - iy as f64, fz - iz as f64);
        let layer = nx * ny;
        let base = ix + iy * nx + iz * layer;
        let v = &self.values[base..base + layer + nx + 2];
        let lerp = |a: f32, b: f32, t: f64| a as f64 + (b as f64 - a as f64) * t;
        let c00 = lerp(v[0], v[1], tx);
        let c10 = lerp(v[nx], v[nx + 1], tx);
        let c01 = lerp(v[layer], v[layer + 1], tx);
        let c11 = lerp(v[layer + nx], v[layer + nx + 1], tx);
        let c0 = c00 + (c10 - c00) * ty;
        let c1 = c01 + (c11 - c01) * ty;
        Some(c0 + (c1 - c0) * tz)
    }

    /// `None` where a ball of radius `clear` about `p` (object frame) stays outside the
    /// object's bounding box ([`SdfGrid::box_clear`]), else the gap to the box of the
    /// ball of `radius` there (less than 0 inside it): the two tests of a clearance
    /// capped at `clear - radius`, the box's offset computed once for both.
    #[inline]
    pub fn box_gap_within(&self, p: &Point3<f64>, radius: f64, clear: f64) -> Option<f64> {
        let d = self.box_offset(p);
        // Written as box_clear's test negated, so that a NaN offset is not clear.
        let outside = d.norm_squared() > clear * clear;
        (!outside).then(|| offset_distance(p, &d) - radius)
    }

    /// The distance from `p` (object frame) to the object's bounding box, 0 inside it:
    /// never above the exact distance to the object, and [`SdfGrid::box_clear`]'s test
    /// (a ball of radius r is clear of the box when this exceeds r).
    fn box_distance(&self, p: &Point3<f64>) -> f64 {
        offset_distance(p, &self.box_offset(p))
    }
}

/// The norm of `p`'s offset `d` from the bounding box; a non-finite point must not read
/// as "far", so it reads as inside (−∞, conservative).
fn offset_distance(p: &Point3<f64>, d: &Vector3<f64>) -> f64 {
    if p.iter().all(|v| v.is_finite()) {
        d.norm()
    } else {
        f64::NEG_INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn grid_error_is_within_its_bound() {
        for name in ["box_c", "bowl"] {
            let o = Object::builtin(name).unwrap();
            let g = SdfGrid::build(&o, 0.005, 0.03).unwrap();
            let (lo, hi) = g.bounds();
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let mut worst: f64 = 0.0;
            for _ in 0..5000 {
                let p = Point3::new(
                    rng.random_range(lo.x..hi.x),
                    rng.random_range(lo.y..hi.y),
                    rng.random_range(lo.z..hi.z),
                );
                let exact = o.signed_distance(&p);
                worst = worst.max((g.distance(&p) - exact).abs());
                assert!(g.lower_bound(&p) <= exact, "{name} at {p}");
            }
            assert!(
                worst <= g.error_bound(),
                "{name}: {worst} > {}",
                g.error_bound()
            );
            // The bound is not vacuous: the typical error is far below it.
            assert!(worst > 0.0);
        }
    }

    #[test]
    fn outside_the_grid_is_a_lower_bound() {
        let o = Object::builtin("box_a").unwrap();
        let g = SdfGrid::build(&o, 0.01, 0.02).unwrap();
        for p in [Point3::new(0.5, 0.0, 0.0), Point3::new(-0.2, 0.3, 0.4)] {
            assert!(g.lower_bound(&p) <= o.signed_distance(&p));
            assert!(g.lower_bound(&p) > 0.0);
        }
        assert_eq!(
            g.lower_bound(&Point3::new(f64::NAN, 0.0, 0.0)),
            f64::NEG_INFINITY
        );
    }

    #[test]
    fn nodes_hold_exact_values() {
        let o = Object::builtin("box_d").unwrap();
        let g = SdfGrid::build(&o, 0.01, 0.02).unwrap();
        let (lo, _) = g.bounds();
        let node = lo + Vector3::new(3.0, 4.0, 5.0) * 0.01;
        assert!((g.distance(&node) - o.signed_distance(&node)).abs() < 1e-6);
        // The centre of the cube is 0.0325 m deep.
        assert!((g.distance(&Point3::origin()) + 0.0325).abs() < g.error_bound());
    }

    #[test]
    fn absurd_parameters_are_errors() {
        let o = Object::builtin("box_d").unwrap();
        assert!(SdfGrid::build(&o, 0.0, 0.01).is_err());
        assert!(SdfGrid::build(&o, -1.0, 0.01).is_err());
        assert!(
            SdfGrid::build(&o, 1e-5, 0.01)
                .unwrap_err()
                .to_string()
                .contains("nodes")
        );
        assert!(SdfGrid::build(&o, 0.01, f64::NAN).is_err());
    }
}
