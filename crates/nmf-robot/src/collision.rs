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

/// The spheres of one configuration in the world: the joint frames and the links'
/// bounding spheres ([`Robot::world_frames`]), and each link's spheres once placed there
/// ([`Robot::world_spheres`] places them all; the checks place only those of links
/// whose bounding sphere comes close enough to matter). Reuse it to avoid allocation.
#[derive(Clone, Debug, Default)]
pub struct WorldSpheres {
    centers: Vec<Point3<f64>>,
    /// Per link, whether its spheres' entries in `centers` belong to these frames.
    placed: Vec<bool>,
    /// World centres of the links' bounding spheres.
    bounds: Vec<Point3<f64>>,
    frames: Vec<Pose>,
}

impl WorldSpheres {
    /// World centres of every sphere, in the order of the [`SphereModel`], after
    /// [`Robot::world_spheres`].
    pub fn centers(&self) -> &[Point3<f64>] {
        assert!(
            self.placed.iter().all(|&p| p),
            "WorldSpheres::centers after world_frames: call Robot::world_spheres"
        );
        &self.centers
    }
}

/// How much closer than its bounding sphere says a link must come to a surface before
/// its own spheres are placed and tested (m): far above the rounding of the transforms,
/// so a link skipped is one whose every sphere the test would find clear.
const BOUND_MARGIN: f64 = 1e-9;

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

    /// Whether the bounding spheres of links `a` and `b` are apart, so none of their
    /// spheres can overlap.
    fn apart(&self, world: &WorldSpheres, a: usize, b: usize) -> bool {
        let reach = self.bound_radius[a] + self.bound_radius[b];
        (world.bounds[a] - world.bounds[b]).norm_squared() >= reach * reach
    }

    /// Whether a sphere of link `a` overlaps a sphere of link `b` (both placed).
    pub(crate) fn overlap(&self, world: &WorldSpheres, a: usize, b: usize) -> bool {
        !self.apart(world, a, b) && self.spheres_overlap(world, a, b)
    }

    /// [`SphereModel::overlap`] past the bounding spheres: a sphere against a sphere.
    fn spheres_overlap(&self, world: &WorldSpheres, a: usize, b: usize) -> bool {
        debug_assert!(world.placed[a] && world.placed[b]);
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

    /// The joint frames and the links' bounding spheres at `q`, each link's own spheres
    /// left to be placed by the checks that need them.
    pub fn world_frames(&self, q: &[f64], out: &mut WorldSpheres) {
        self.joint_frames_into(q, &mut out.frames);
        let m = &self.spheres;
        out.centers.resize(m.len(), Point3::origin());
        out.placed.clear();
        out.placed.resize(self.links.len(), false);
        out.bounds.clear();
        for (l, c) in self.links.iter().zip(&m.bound_center) {
            let frame = l.joint.map_or(&self.base, |k| &out.frames[k]);
            out.bounds.push(frame * Point3::from(*c));
        }
    }

    /// World positions of every sphere at `q` ([`WorldSpheres::centers`]).
    pub fn world_spheres(&self, q: &[f64], out: &mut WorldSpheres) {
        self.world_frames(q, out);
        self.place_all(out);
    }

    /// Places the spheres the checks since [`Robot::world_frames`] left unplaced, so that
    /// [`WorldSpheres::centers`] holds them all: [`Robot::world_spheres`] in two steps, for
    /// a caller that needs every centre only once its checks have passed.
    pub fn place_all(&self, world: &mut WorldSpheres) {
        for l in 0..self.links.len() {
            self.place(world, l);
        }
    }

    /// Places link `l`'s spheres in the world, if not yet done for these frames.
    fn place(&self, world: &mut WorldSpheres, l: usize) {
        if world.placed[l] {
            return;
        }
        let m = &self.spheres;
        let frame = self.links[l].joint.map_or(&self.base, |k| &world.frames[k]);
        for i in m.range(l) {
            world.centers[i] = frame * Point3::from(m.center[i]);
        }
        world.placed[l] = true;
    }

    /// The TCP pose at the configuration of `world` (the last [`Robot::world_frames`]),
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

    /// Whether any self-collision pair of links has overlapping spheres.
    pub fn self_collides(&self, world: &mut WorldSpheres) -> bool {
        let m = &self.spheres;
        m.pairs.iter().any(|&(a, b)| {
            if m.apart(world, a, b) {
                return false;
            }
            self.place(world, a);
            self.place(world, b);
            m.spheres_overlap(world, a, b)
        })
    }

    /// Whether a moving link's sphere reaches down to the table top (z ≤ `table_height`
    /// in the world frame). Links fixed to the base stand on the table and are skipped,
    /// and so is `skip_link` (e.g. the gripper, when an exact check covers it).
    pub fn hits_table(
        &self,
        world: &mut WorldSpheres,
        table_height: f64,
        skip_link: Option<usize>,
    ) -> bool {
        let m = &self.spheres;
        self.checked(skip_link).any(|l| {
            // A link clear of the table by its bounding sphere is clear by its spheres.
            if self.links[l].joint.is_none()
                || world.bounds[l].z - m.bound_radius[l] > table_height + BOUND_MARGIN
            {
                return false;
            }
            self.place(world, l);
            m.range(l)
                .any(|i| world.centers[i].z - m.radius[i] <= table_height)
        })
    }

    /// Whether any sphere (but those of `skip_link`) may touch the object whose grid is
    /// `grid` and whose pose in the world is `object_pose` (conservative, see
    /// [`SdfGrid::is_clear`]).
    pub fn hits_object(
        &self,
        world: &mut WorldSpheres,
        object_pose: &Pose,
        grid: &SdfGrid,
        skip_link: Option<usize>,
    ) -> bool {
        let to_object = object_pose.inverse();
        let m = &self.spheres;
        self.checked(skip_link).any(|l| {
            // Clear of the object's box by its bounding sphere: each sphere is too.
            let bound = to_object * world.bounds[l];
            if grid.box_clear(&bound, m.bound_radius[l] + BOUND_MARGIN) {
                return false;
            }
            self.place(world, l);
            m.range(l)
                .any(|i| !grid.is_clear(&(to_object * world.centers[i]), m.radius[i]))
        })
    }

    /// Indices of all links but `skip_link`.
    fn checked(&self, skip_link: Option<usize>) -> impl Iterator<Item = usize> + use<> {
        (0..self.links.len()).filter(move |&l| Some(l) != skip_link)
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
