//! A simulated depth camera: the partial point cloud a sensor shows of an object.
//!
//! A pinhole sensor casts one ray a pixel against the object's mesh. What it returns
//! is what a stereo depth camera returns: only the surfaces it faces (the first hit of
//! each ray), depth noise that grows with the square of the depth, pixels that return
//! nothing at random, and nothing from surfaces seen at a grazing angle.

use nalgebra::{Point3, Vector3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Error, Object, Result, SurfaceSample};

/// A depth sensor (`[camera]`): its image and its errors — the defaults are a RealSense
/// D435's depth stream at 640 × 480 —, where evaluations place it, and the views
/// training draws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// Image width (pixels; the pixels are square).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Vertical field of view (degrees).
    pub fov_deg: f64,
    /// Standard deviation of the depth error at 1 m depth (m); at depth z it is this
    /// times z², as a stereo sensor's is.
    pub depth_noise: f64,
    /// Probability that a pixel returns no depth.
    pub dropout: f64,
    /// Surfaces seen at more than this angle between the ray and their normal
    /// (degrees) return no depth.
    pub grazing_deg: f64,
    /// Nearest and farthest depth the sensor returns (m).
    pub range: [f64; 2],
    /// Where evaluations place the eye (world frame, m; the robot's base at the origin,
    /// the table at z = 0); it looks at the object's centre where the episode starts.
    pub eye: [f64; 3],
    /// The views training draws (`train.partial_clouds`).
    pub views: ViewRange,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            width: 640,
            height: 480,
            fov_deg: 58.0,
            depth_noise: 0.002,
            dropout: 0.05,
            grazing_deg: 80.0,
            range: [0.1, 3.0],
            eye: [1.1, -0.4, 0.5],
            views: ViewRange::default(),
        }
    }
}

/// A pixel's ray, the depth it met the object at, and the surface normal there.
type Hit = (Vector3<f64>, f64, Vector3<f64>);

/// Where a camera looks from, in the object's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub eye: Point3<f64>,
    pub target: Point3<f64>,
    /// The world's up (the image's up is as near it as the viewing direction allows).
    pub up: Vector3<f64>,
}

/// The views training draws: the eye at a random azimuth around the object's centre, at
/// a distance and an elevation above the table plane drawn uniformly from these ranges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ViewRange {
    /// Distance from the eye to the object's centre (m).
    pub distance: [f64; 2],
    /// Elevation of the eye above the table plane, seen from the object's centre
    /// (degrees).
    pub elevation_deg: [f64; 2],
}

impl Default for ViewRange {
    fn default() -> Self {
        ViewRange {
            distance: [0.4, 0.9],
            elevation_deg: [15.0, 75.0],
        }
    }
}

fn invalid(name: &'static str, message: String) -> Error {
    Error::InvalidParameter { name, message }
}

fn ordered(name: &'static str, r: [f64; 2], lo: f64, hi: f64) -> Result<()> {
    if r.iter().all(|v| v.is_finite()) && lo <= r[0] && r[0] <= r[1] && r[1] <= hi {
        Ok(())
    } else {
        Err(invalid(
            name,
            format!("{r:?} must be an ordered pair within [{lo}, {hi}]"),
        ))
    }
}

impl Camera {
    /// The most pixels an image may have (a 4K sensor).
    pub const MAX_PIXELS: usize = 4096 * 2160;

    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width * self.height > Self::MAX_PIXELS {
            return Err(invalid(
                "camera.width, camera.height",
                format!(
                    "{} × {} pixels; between 1 and {} pixels are allowed",
                    self.width,
                    self.height,
                    Self::MAX_PIXELS
                ),
            ));
        }
        if !(self.fov_deg > 1.0 && self.fov_deg < 170.0) {
            return Err(invalid(
                "camera.fov_deg",
                format!("{} must be within (1, 170) degrees", self.fov_deg),
            ));
        }
        if !(self.depth_noise >= 0.0 && self.depth_noise <= 0.1) {
            return Err(invalid(
                "camera.depth_noise",
                format!("{} must be within [0, 0.1] m", self.depth_noise),
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(invalid(
                "camera.dropout",
                format!("{} must be within [0, 1)", self.dropout),
            ));
        }
        if !(self.grazing_deg > 0.0 && self.grazing_deg <= 90.0) {
            return Err(invalid(
                "camera.grazing_deg",
                format!("{} must be within (0, 90] degrees", self.grazing_deg),
            ));
        }
        ordered("camera.range", self.range, 0.0, 100.0)?;
        if self.range[0] == self.range[1] {
            return Err(invalid(
                "camera.range",
                format!("{:?} is empty", self.range),
            ));
        }
        if !self.eye.iter().all(|v| v.is_finite()) {
            return Err(invalid(
                "camera.eye",
                format!("{:?} must be finite", self.eye),
            ));
        }
        self.views.validate()
    }

    /// The view from [`Camera::eye`] of `object` standing at `pose` (object frame to
    /// world), in the object's frame: looking at the centre of its bounding box, the
    /// world's +z up.
    pub fn view_of(&self, object: &Object, pose: &crate::Pose) -> View {
        let (lo, hi) = object.bounds();
        View {
            eye: pose.inverse_transform_point(&Point3::from(self.eye)),
            target: nalgebra::center(&lo, &hi),
            up: pose.inverse_transform_vector(&Vector3::z()),
        }
    }

    /// The focal length in pixels.
    fn focal(&self) -> f64 {
        self.height as f64 / 2.0 / (self.fov_deg.to_radians() / 2.0).tan()
    }

    /// The points of `object` the camera sees from `view`, in the object's frame, with
    /// the normals of the surfaces they lie on (turned toward the camera). Only the pixels
    /// whose rays can meet the object's bounding box are cast. The same seed gives the
    /// same points; an object out of view gives none.
    pub fn capture(&self, object: &Object, view: &View, seed: u64) -> Result<SurfaceSample> {
        self.validate()?;
        let forward = view.target - view.eye;
        let (Some(forward), true) = (
            forward.try_normalize(1e-9),
            view.eye
                .coords
                .iter()
                .chain(view.up.iter())
                .all(|v| v.is_finite()),
        ) else {
            return Err(invalid(
                "camera view",
                format!(
                    "the eye {:?} and target {:?} must be distinct finite points",
                    view.eye, view.target
                ),
            ));
        };
        // Looking along the up vector (a camera straight above the table), any
        // direction across the view will do for the image's rows.
        let right = forward
            .cross(&view.up)
            .try_normalize(1e-9)
            .or_else(|| forward.cross(&Vector3::x()).try_normalize(1e-6))
            .unwrap_or_else(|| forward.cross(&Vector3::y()).normalize());
        // Image x to the right, y down, z forward.
        let down = forward.cross(&right);
        let f = self.focal();
        let (cx, cy) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        let (lo, hi) = object.bounds();
        let mut window = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for i in 0..8 {
            let corner = Point3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let d = corner - view.eye;
            let z = d.dot(&forward);
            if z <= 1e-6 {
                return Err(invalid(
                    "camera view",
                    format!(
                        "the eye {:?} is inside or beside the object's bounding box; the \
                         whole object must lie in front of the camera",
                        view.eye
                    ),
                ));
            }
            let (u, v) = (cx + f * d.dot(&right) / z, cy + f * d.dot(&down) / z);
            window = [
                window[0].min(u),
                window[1].min(v),
                window[2].max(u),
                window[3].max(v),
            ];
        }
        let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
        let (u0, v0) = (
            clamp(window[0].floor(), self.width),
            clamp(window[1].floor(), self.height),
        );
        let (u1, v1) = (
            clamp(window[2].ceil(), self.width),
            clamp(window[3].ceil(), self.height),
        );
        let columns = u1.saturating_sub(u0);
        let pixels = columns * v1.saturating_sub(v0);
        let max_t = self.range[1] * 2.0;
        let cos_grazing = self.grazing_deg.to_radians().cos();
        // The casts run in parallel; the noise is drawn after them in pixel order.
        // Per pixel: the ray, the depth, the normal toward the camera.
        let hits: Vec<Option<Hit>> = (0..pixels)
            .into_par_iter()
            .map(|i| {
                let (u, v) = (
                    (u0 + i % columns) as f64 + 0.5,
                    (v0 + i / columns) as f64 + 0.5,
                );
                let dir = (forward + right * ((u - cx) / f) + down * ((v - cy) / f)).normalize();
                let (t, normal) = object.cast_ray(&view.eye, &dir, max_t)?;
                let z = t * dir.dot(&forward);
                let normal = normal.try_normalize(1e-12)?;
                let normal = if normal.dot(&dir) > 0.0 {
                    -normal
                } else {
                    normal
                };
                (-dir.dot(&normal) >= cos_grazing && z >= self.range[0] && z <= self.range[1])
                    .then_some((dir, z, normal))
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut seen = SurfaceSample {
            points: Vec::new(),
            normals: Vec::new(),
        };
        for (dir, z, normal) in hits.into_iter().flatten() {
            // Drawn for every hit, kept or not, so one pixel's fate does not move the
            // others' noise.
            let keep = rng.random::<f64>() >= self.dropout;
            let noise: f64 = rng.sample(rand_distr::StandardNormal);
            if keep {
                let measured = z + self.depth_noise * z * z * noise;
                seen.points
                    .push(view.eye + dir * (measured / dir.dot(&forward)));
                seen.normals.push(normal);
            }
        }
        Ok(seen)
    }
}

impl ViewRange {
    pub fn validate(&self) -> Result<()> {
        ordered("camera.views.distance", self.distance, 0.0, 100.0)?;
        if self.distance[0] <= 0.0 {
            return Err(invalid(
                "camera.views.distance",
                format!("{:?} must be positive", self.distance),
            ));
        }
        ordered(
            "camera.views.elevation_deg",
            self.elevation_deg,
            -89.0,
            89.0,
        )
    }

    /// A view of `object` from this range, looking at the centre of its bounding box;
    /// `up` is the table's normal in the object's frame.
    pub fn draw(&self, object: &Object, up: &Vector3<f64>, rng: &mut impl Rng) -> View {
        let (lo, hi) = object.bounds();
        let target = nalgebra::center(&lo, &hi);
        let up = up.try_normalize(1e-12).unwrap_or_else(Vector3::z);
        // Any unit vector across `up` starts the azimuth.
        let across = up
            .cross(&Vector3::x())
            .try_normalize(1e-6)
            .unwrap_or_else(|| up.cross(&Vector3::y()).normalize());
        let side = up.cross(&across);
        let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
        let lerp = |r: [f64; 2], s: f64| r[0] + (r[1] - r[0]) * s;
        let elevation = lerp(self.elevation_deg, rng.random()).to_radians();
        let distance = lerp(self.distance, rng.random());
        let horizontal = across * azimuth.cos() + side * azimuth.sin();
        let dir = horizontal * elevation.cos() + up * elevation.sin();
        View {
            eye: target + dir * distance,
            target,
            up,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HALF: [f64; 3] = [0.025, 0.03, 0.035];

    fn cuboid() -> Object {
        Object::cuboid("box", HALF.map(|h| 2.0 * h)).unwrap()
    }

    fn exact() -> Camera {
        Camera {
            depth_noise: 0.0,
            dropout: 0.0,
            ..Camera::default()
        }
    }

    fn view(eye: [f64; 3]) -> View {
        View {
            eye: Point3::from(eye),
            target: Point3::origin(),
            up: Vector3::z(),
        }
    }

    /// Which faces of the box (axis, sign) a point lies on.
    fn faces(p: &Point3<f64>) -> Vec<(usize, bool)> {
        (0..3)
            .flat_map(|a| [(a, true), (a, false)])
            .filter(|&(a, s)| (p[a] - if s { HALF[a] } else { -HALF[a] }).abs() < 1e-9)
            .collect()
    }

    #[test]
    fn a_noiseless_view_holds_the_faces_it_faces_and_no_others() {
        let o = cuboid();
        let view = exact().capture(&o, &view([0.5, 0.2, 0.3]), 1).unwrap();
        let points = &view.points;
        assert!(points.len() > 1000, "{} points", points.len());
        let mut seen = [[0usize; 2]; 3];
        for (p, n) in points.iter().zip(&view.normals) {
            assert!(o.signed_distance(p).abs() < 1e-9, "{p:?} off the surface");
            // The normal is the face's, turned toward the eye.
            assert!(n.dot(&(Point3::new(0.5, 0.2, 0.3) - p)) > 0.0);
            for (a, s) in faces(p) {
                seen[a][s as usize] += 1;
            }
        }
        // The eye is on the +x, +y, +z side of every face's plane: it sees those three.
        for (a, counts) in seen.iter().enumerate() {
            assert_eq!(counts[0], 0, "a hidden face of axis {a} was seen");
            assert!(counts[1] > 50, "the facing face of axis {a}: {counts:?}");
        }
    }

    #[test]
    fn depth_noise_grows_with_the_square_of_the_depth() {
        let o = cuboid();
        let camera = Camera {
            depth_noise: 0.004,
            ..exact()
        };
        let spread = |d: f64| {
            let points = camera.capture(&o, &view([d, 0.0, 0.0]), 7).unwrap().points;
            assert!(points.len() > 500, "{} points at {d} m", points.len());
            // Looking straight at the +x face: the depth error is the error in x.
            let e: Vec<f64> = points.iter().map(|p| p.x - HALF[0]).collect();
            let mean = e.iter().sum::<f64>() / e.len() as f64;
            (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / e.len() as f64).sqrt()
        };
        for d in [0.4, 0.8] {
            let z: f64 = d - HALF[0];
            let want = 0.004 * z * z;
            let got = spread(d);
            assert!(
                (got / want - 1.0).abs() < 0.15,
                "at {d} m: {got} against {want}"
            );
        }
    }

    #[test]
    fn dropout_drops_its_share_and_a_seed_is_its_points() {
        let o = cuboid();
        let v = view([0.5, 0.2, 0.3]);
        let all = exact().capture(&o, &v, 3).unwrap().len() as f64;
        let camera = Camera {
            dropout: 0.3,
            ..Camera::default()
        };
        let kept = camera.capture(&o, &v, 3).unwrap();
        assert!((kept.len() as f64 / all - 0.7).abs() < 0.05);
        assert_eq!(kept, camera.capture(&o, &v, 3).unwrap());
        assert_ne!(kept, camera.capture(&o, &v, 4).unwrap());
        // In front of the camera but outside its image: nothing, and no error.
        let aside = View {
            eye: Point3::new(0.5, 0.0, 0.0),
            target: Point3::new(-0.5, 2.0, 0.0),
            up: Vector3::z(),
        };
        assert!(camera.capture(&o, &aside, 3).unwrap().is_empty());
    }

    #[test]
    fn a_camera_straight_above_sees_the_top() {
        let o = cuboid();
        let points = exact()
            .capture(&o, &view([0.0, 0.0, 0.6]), 1)
            .unwrap()
            .points;
        assert!(!points.is_empty());
        assert!(points.iter().all(|p| (p.z - HALF[2]).abs() < 1e-9));
    }

    #[test]
    fn drawn_views_keep_to_their_range_above_the_table() {
        let o = cuboid();
        let range = ViewRange::default();
        // The table's up is the object's −y: the box lies on its +y face.
        let up = -Vector3::y();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for i in 0..100 {
            let v = range.draw(&o, &up, &mut rng);
            let d = v.eye - v.target;
            let elevation = (d.normalize().dot(&up)).asin().to_degrees();
            assert!(d.norm() >= range.distance[0] - 1e-12 && d.norm() <= range.distance[1] + 1e-12);
            assert!(
                elevation >= range.elevation_deg[0] - 1e-9
                    && elevation <= range.elevation_deg[1] + 1e-9
            );
            let points = exact().capture(&o, &v, i).unwrap().points;
            assert!(points.len() > 300, "view {i}: {} points", points.len());
            // The face against the table (+y, below the eye whatever its azimuth) is
            // never seen.
            assert!(points.iter().all(|p| p.y < HALF[1] - 1e-9));
        }
    }

    #[test]
    fn the_evaluation_view_is_the_eye_in_the_object_frame() {
        let o = cuboid();
        // The box on its side (its +y face down) at (0.5, 0, 0.03), turned about z.
        let pose = crate::Pose::from_parts(
            nalgebra::Translation3::new(0.5, 0.0, HALF[1]),
            nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.4),
        );
        let camera = Camera {
            eye: [1.1, -0.4, 0.5],
            ..exact()
        };
        let v = camera.view_of(&o, &pose);
        assert!((pose * v.eye - Point3::from(camera.eye)).norm() < 1e-12);
        assert!((pose * v.up - Vector3::z()).norm() < 1e-12);
        assert_eq!(v.target, Point3::origin());
        let points = camera.capture(&o, &v, 0).unwrap().points;
        assert!(points.len() > 300);
        // The world's lowest face is the one on the table: never seen.
        let lowest = points
            .iter()
            .map(|p| (pose * p).z)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest > 1e-6, "{lowest}");
    }

    #[test]
    fn impossible_cameras_and_views_are_refused() {
        let o = cuboid();
        let v = view([0.5, 0.2, 0.3]);
        let bad = |c: Camera| c.capture(&o, &v, 0).unwrap_err().to_string();
        assert!(
            bad(Camera {
                dropout: 1.0,
                ..exact()
            })
            .contains("camera.dropout")
        );
        assert!(
            bad(Camera {
                fov_deg: 0.0,
                ..exact()
            })
            .contains("camera.fov_deg")
        );
        assert!(
            bad(Camera {
                width: 0,
                ..exact()
            })
            .contains("camera.width")
        );
        assert!(
            bad(Camera {
                range: [1.0, 0.5],
                ..exact()
            })
            .contains("camera.range")
        );
        assert!(
            bad(Camera {
                depth_noise: f64::NAN,
                ..exact()
            })
            .contains("camera.depth_noise")
        );
        let inside = exact().capture(&o, &view([0.01, 0.0, 0.0]), 0).unwrap_err();
        assert!(inside.to_string().contains("inside or beside"), "{inside}");
        let nowhere = View { target: v.eye, ..v };
        assert!(exact().capture(&o, &nowhere, 0).is_err());
        assert!(
            bad(Camera {
                eye: [f64::NAN, 0.0, 0.0],
                ..exact()
            })
            .contains("camera.eye")
        );
        let range = ViewRange {
            distance: [0.0, 1.0],
            ..ViewRange::default()
        };
        assert!(
            range
                .validate()
                .unwrap_err()
                .to_string()
                .contains("camera.views.distance")
        );
    }
}
