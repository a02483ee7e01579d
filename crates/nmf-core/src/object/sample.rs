//! Area-weighted surface sampling (the point clouds the fields encode) and PLY output.

use std::io::Write;
use std::path::Path;

use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Object, triangle_area};
use crate::{Error, Result, io::write_atomically};

/// Points on an object's surface with their outward unit normals, in the object frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceSample {
    pub points: Vec<Point3<f64>>,
    pub normals: Vec<Vector3<f64>>,
}

/// PLY encodings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
}

impl Object {
    /// The most surface points [`Object::sample_surface`] draws (48 MB of points and
    /// normals).
    pub const MAX_SAMPLES: usize = 2_000_000;

    /// `n` points drawn uniformly by area over the surface (a triangle is chosen with
    /// probability proportional to its area, then a uniform point in it), each with its
    /// triangle's outward normal. The same seed gives the same sample.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Result<SurfaceSample> {
        if !(1..=Self::MAX_SAMPLES).contains(&n) {
            return Err(Error::param(
                "points",
                format!(
                    "{n} points asked; between 1 and {} can be sampled",
                    Self::MAX_SAMPLES
                ),
            ));
        }
        let mut cdf = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0;
        for t in &self.triangles {
            total += triangle_area(&self.vertices, t);
            cdf.push(total);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        for _ in 0..n {
            let pick = rng.random::<f64>() * total;
            let i = cdf.partition_point(|&c| c <= pick).min(cdf.len() - 1);
            let [a, b, c] = self.triangles[i].map(|k| self.vertices[k as usize]);
            // Uniform barycentric coordinates by the square-root trick.
            let (r1, r2): (f64, f64) = (rng.random(), rng.random());
            let s = r1.sqrt();
            let p = a.coords * (1.0 - s) + b.coords * (s * (1.0 - r2)) + c.coords * (s * r2);
            points.push(Point3::from(p));
            normals.push((b - a).cross(&(c - a)).normalize());
        }
        Ok(SurfaceSample { points, normals })
    }
}

impl SurfaceSample {
    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Writes the sample as a PLY point cloud (`x y z nx ny nz`, 32-bit floats), through
    /// a temporary file so that a failed write never leaves a partial file.
    pub fn write_ply(&self, path: &Path, format: PlyFormat) -> Result<()> {
        write_atomically(path, |w| self.encode_ply(w, format))
    }

    /// The PLY encoding of the sample.
    pub fn encode_ply(&self, w: &mut dyn Write, format: PlyFormat) -> std::io::Result<()> {
        let enc = match format {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
        };
        write!(
            w,
            "ply\nformat {enc} 1.0\ncomment nmf surface sample, object frame, metres\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\nend_header\n",
            self.len()
        )?;
        for (p, n) in self.points.iter().zip(&self.normals) {
            let v = [p.x, p.y, p.z, n.x, n.y, n.z].map(|x| x as f32);
            match format {
                PlyFormat::Ascii => {
                    writeln!(w, "{} {} {} {} {} {}", v[0], v[1], v[2], v[3], v[4], v[5])?
                }
                PlyFormat::BinaryLittleEndian => {
                    for x in v {
                        w.write_all(&x.to_le_bytes())?;
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_on_the_surface_with_outward_normals() {
        for name in crate::object::BUILTIN_OBJECTS {
            let o = Object::builtin(name).unwrap();
            let s = o.sample_surface(2000, 1).unwrap();
            for (p, n) in s.points.iter().zip(&s.normals) {
                assert!(o.signed_distance(p).abs() < 1e-9, "{name}");
                assert!((n.norm() - 1.0).abs() < 1e-9);
                assert!(
                    o.signed_distance(&(p + n * 1e-4)) > 0.0,
                    "{name}: normal points in"
                );
            }
        }
    }

    #[test]
    fn sampling_is_area_weighted() {
        // box_b is 0.04 × 0.065 × 0.18: the ±x faces hold 2·0.065·0.18 / area of it.
        let o = Object::builtin("box_b").unwrap();
        let s = o.sample_surface(20_000, 5).unwrap();
        let on_x = s.normals.iter().filter(|n| n.x.abs() > 0.5).count() as f64;
        let want = 2.0 * 0.065 * 0.18 / o.area();
        assert!(
            (on_x / 20_000.0 - want).abs() < 0.015,
            "{} vs {want}",
            on_x / 20_000.0
        );
    }

    #[test]
    fn same_seed_same_bytes() {
        let o = Object::builtin("bowl").unwrap();
        let enc = |seed, f| {
            let mut v = Vec::new();
            o.sample_surface(100, seed)
                .unwrap()
                .encode_ply(&mut v, f)
                .unwrap();
            v
        };
        assert_eq!(enc(3, PlyFormat::Ascii), enc(3, PlyFormat::Ascii));
        assert_ne!(enc(3, PlyFormat::Ascii), enc(4, PlyFormat::Ascii));
        let bin = enc(3, PlyFormat::BinaryLittleEndian);
        let header_end = bin.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(bin.len() - header_end, 100 * 6 * 4);
        assert!(o.sample_surface(0, 0).is_err());
    }
}
