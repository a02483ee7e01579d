//! The robot's sphere model: spheres per link (from the URDF's collision geometry, plus
//! attached ones such as the gripper's), the self-collision pairs, and checks against
//! itself, the table plane and an object's signed-distance grid.

use nalgebra::{Matrix6xX, Point3, Vector3};
use nmf_core::spheres::Sphere;
use nmf_core::{Pose, SdfGrid};

use crate::Robot;
use crate::model::Link;

/// Spheres of every link, expressed in the frame of the joint that moves the link, and
/// the link pairs checked for self-collision.
#[derive(Clone, Debug)]
pub struct SphereModel {
    /// Per sphere: joint frame (`None`: the base), centre in it, radius, owning link.
    joint: Vec<Option<usize>>,
    center: Vec<Vector3<f64>>,
    radius: Vec<f64>,
    /// `spheres of link l` = `ranges[l].0 .. ranges[l].1`.
    ranges: Vec<(usize, usize)>,
    /// Spheres per link in the link's own frame, as given.
    local: Vec<Vec<Sphere>>,
    /// Per link, a sphere around all of its spheres (joint frame, like `center`), so
    /// that a self-collision pair far apart costs one test.
    bound_center: Vec<Vector3<f64>>,
    bound_radius: Vec<f64>,
    pairs: Vec<(usize, usize)>,
}

/// World positions of all spheres for one configuration; reuse it to avoid allocation.
#[derive(Clone, Debug, Default)]
pub struct WorldSpheres {
    pub centers: Vec<Point3<f64>>,
    /// World centres of the links' bounding spheres.
    bounds: Vec<Point3<f64>>,
    frames: Vec<Pose>,
}

impl SphereModel {
    pub(crate) fn new(links: &[Link], local: Vec<Vec<Sphere>>) -> SphereModel {
        let mut m = SphereModel {
            joint: Vec::new(),
            center: Vec::new(),
            radius: Vec::new(),
            ranges: Vec::new(),
            local,
            bound_center: Vec::new(),
            bound_radius: Vec::new(),
            pairs: Vec::new(),
        };
        for (l, spheres) in links.iter().zip(&m.local) {
            let start = m.radius.len();
            for s in spheres {
                m.joint.push(l.joint);
                m.center.push((l.offset * Point3::from(s.center)).coords);
                m.radius.push(s.radius);
            }
            m.ranges.push((start, m.radius.len()));
            let bound = nmf_core::spheres::enclosing(spheres);
            m.bound_center
                .push((l.offset * Point3::from(bound.center)).coords);
            m.bound_radius.push(bound.radius);
        }
        // Links moved by the same joint or by neighbouring joints are never checked
        // against each other: they touch at the joint by construction.
        let level = |l: &Link| l.joint.map_or(-1, |k| k as i64);
        for a in 0..links.len() {
            for b in a + 1..links.len() {
                let has = |i: usize| m.ranges[i].1 > m.ranges[i].0;
                if has(a) && has(b) && (level(&links[a]) - level(&links[b])).abs() > 1 {
                    m.pairs.push((a, b));
                }
            }
        }
        m
    }

    /// Stops checking the pairs `touching` says are in contact (see
    /// [`crate::Robot::attach_spheres`]); returns them.
    pub(crate) fn drop_pairs(
        &mut self,
        mut touching: impl FnMut(&SphereModel, usize, usize) -> bool,
    ) -> Vec<(usize, usize)> {
        let (drop, keep) = self.pairs.iter().partition(|&&(a, b)| touching(self, a, b));
        self.pairs = keep;
        drop
    }

    pub(crate) fn per_link_local(&self) -> Vec<Vec<Sphere>> {
        self.local.clone()
    }

    /// Spheres of link `l` in its own frame.
    pub fn link_spheres(&self, l: usize) -> &[Sphere] {
        &self.local[l]
    }

    /// Total number of spheres.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Link index pairs checked for self-collision.
    pub fn self_collision_pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// Radius of sphere `i`.
    pub fn radius(&self, i: usize) -> f64 {
        self.radius[i]
    }

    /// Whether a sphere of link `a` overlaps a sphere of link `b`.
    pub(crate) fn overlap(&self, world: &WorldSpheres, a: usize, b: usize) -> bool {
        let reach = self.bound_radius[a] + self.bound_radius[b];
        if (world.bounds[a] - world.bounds[b]).norm_squared() >= reach * reach {
            return false;
        }
        self.range(a).any(|i| {
            self.range(b).any(|k| {
                let r = self.radius[i] + self.radius[k];
                (world.centers[i] - world.centers[k]).norm_squared() < r * r
            })
        })
    }

    /// Index range of the spheres of link `l`.
    pub fn range(&self, l: usize) -> std::ops::Range<usize> {
        self.ranges[l].0..self.ranges[l].1
    }
}

impl Robot {
    /// The sphere model.
    pub fn spheres(&self) -> &SphereModel {
        &self.spheres
    }

    /// World positions of every sphere at `q`.
    pub fn world_spheres(&self, q: &[f64], out: &mut WorldSpheres) {
        let mut frames = std::mem::take(&mut out.frames);
        self.joint_frames_into(q, &mut frames);
        out.centers.clear();
        out.bounds.clear();
        let m = &self.spheres;
        let frame = |j: &Option<usize>| match j {
            Some(k) => &frames[*k],
            None => &self.base,
        };
        for (j, c) in m.joint.iter().zip(&m.center) {
            out.centers.push(frame(j) * Point3::from(*c));
        }
        for (l, c) in self.links.iter().zip(&m.bound_center) {
            out.bounds.push(frame(&l.joint) * Point3::from(*c));
        }
        out.frames = frames;
    }

    /// The TCP pose at the configuration of `world` (the last [`Robot::world_spheres`]),
    /// from the joint frames kept there: no second pass of forward kinematics.
    pub fn tcp_of(&self, world: &WorldSpheres) -> Pose {
        self.tcp_at(&world.frames)
    }

    /// The TCP pose and the Jacobian ([`Robot::tcp_and_jacobian`]) at the configuration
    /// of `world`, from its joint frames.
    pub fn tcp_and_jacobian_of(&self, world: &WorldSpheres) -> (Pose, Matrix6xX<f64>) {
        let tcp = self.tcp_of(world);
        (tcp, self.jacobian_at(&world.frames, &tcp))
    }

    /// Whether any self-collision pair of links has overlapping spheres at `q`.
    pub fn self_collides(&self, world: &WorldSpheres) -> bool {
        self.spheres
            .pairs
            .iter()
            .any(|&(a, b)| self.spheres.overlap(world, a, b))
    }

    /// Whether a moving link's sphere reaches down to the table top (z ≤ `table_height`
    /// in the world frame). Links fixed to the base stand on the table and are skipped,
    /// and so is `skip_link` (e.g. the gripper, when an exact check covers it).
    pub fn hits_table(
        &self,
        world: &WorldSpheres,
        table_height: f64,
        skip_link: Option<usize>,
    ) -> bool {
        let m = &self.spheres;
        self.checked(skip_link)
            .any(|i| m.joint[i].is_some() && world.centers[i].z - m.radius[i] <= table_height)
    }

    /// Whether any sphere (but those of `skip_link`) may touch the object whose grid is
    /// `grid` and whose pose in the world is `object_pose` (conservative, see
    /// [`SdfGrid::is_clear`]).
    pub fn hits_object(
        &self,
        world: &WorldSpheres,
        object_pose: &Pose,
        grid: &SdfGrid,
        skip_link: Option<usize>,
    ) -> bool {
        let to_object = object_pose.inverse();
        let m = &self.spheres;
        self.checked(skip_link)
            .any(|i| !grid.is_clear(&(to_object * world.centers[i]), m.radius[i]))
    }

    /// Indices of all spheres but those of `skip_link`.
    fn checked(&self, skip_link: Option<usize>) -> impl Iterator<Item = usize> + '_ {
        let skip = skip_link.map_or(0..0, |l| self.spheres.range(l));
        (0..self.spheres.len()).filter(move |i| !skip.contains(i))
    }

    /// Names of the link pairs in self-collision at `q` (for diagnostics).
    pub fn colliding_pairs(&self, q: &[f64]) -> Vec<(String, String)> {
        let mut world = WorldSpheres::default();
        self.world_spheres(q, &mut world);
        let m = &self.spheres;
        m.pairs
            .iter()
            .filter(|&&(a, b)| m.overlap(&world, a, b))
            .map(|&(a, b)| (self.links[a].name.clone(), self.links[b].name.clone()))
            .collect()
    }
}
