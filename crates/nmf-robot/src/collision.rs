//! The robot's sphere model: spheres per link (from the URDF's collision geometry, plus
//! attached ones such as the gripper's), the self-collision pairs, and checks against
//! itself, the table plane and an object's signed-distance grid.

use nalgebra::{Matrix6xX, Point3, Vector3};
use nmf_core::collision::{self, CLEARANCE_MARGIN};
use nmf_core::spheres::Sphere;
use nmf_core::{Pose, SdfGrid};

use crate::Robot;
use crate::model::{JointKind, Link};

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

/// Bounds on how far the arm's balls (its links' bounding spheres and spheres) move along
/// a straight joint-space segment, from [`Robot::sweep`]; any part of the segment moves
/// them at most its share of that.
///
/// A point riding on joint k's frame no farther than ρ from its origin gets the lesser of
/// two bounds. The chain's: each revolute joint j ≤ k turns it about an axis through j's
/// origin, no farther from it than the chain's offsets (and prismatic travels) laid end
/// to end out to joint k, plus ρ; each prismatic joint moves it by its own travel. And
/// the path's: its speed along the segment differs from its mean (its displacement end
/// to end, measured) by at most half the bound K on its acceleration, which for joint
/// changes Δq is Σ over revolute j of |Δq_j| L_j (3 W_j + |Δq_j|) plus Σ over prismatic
/// j of 2 |Δq_j| W_j, with L_j the chain's arm from j and W_j the revolute turns before
/// j: the turns change the axes' directions and the arms they act on.
#[derive(Clone, Debug, Default)]
pub struct Sweep {
    /// Per joint k, the chain's bound is reach[k] + turn[k] · ρ ...
    reach: Vec<f64>,
    turn: Vec<f64>,
    /// ... and K is bend_reach[k] + bend_turn[k] · ρ.
    bend_reach: Vec<f64>,
    bend_turn: Vec<f64>,
    /// Per link, the bound of its bounding sphere's centre and of any point within it.
    bound: Vec<f64>,
    sphere: Vec<f64>,
}

impl Sweep {
    /// The farthest (m) a point on joint `k`'s frame (none: the base), within `lever` of
    /// its origin and `end_move` from where it starts to where it ends, moves over the
    /// segment: rounded up, so that rounding never leaves it below the true bound.
    pub fn rate(&self, k: Option<usize>, lever: f64, end_move: f64) -> f64 {
        k.map_or(0.0, |k| {
            let chain = self.reach[k] + self.turn[k] * lever;
            let path = end_move + 0.5 * (self.bend_reach[k] + self.bend_turn[k] * lever);
            chain.min(path) * (1.0 + 1e-12)
        })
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

    /// The farthest any point of link `l`'s spheres can be from its joint frame's origin:
    /// the lever of [`Sweep::rate`].
    fn lever(&self, l: usize) -> f64 {
        self.bound_center[l].norm() + self.bound_radius[l]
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

    /// The bounds of [`Sweep`] for the straight joint-space segment from `qa` to `qb`,
    /// whose spheres `wa` and `wb` hold, every link's placed.
    pub fn sweep(
        &self,
        qa: &[f64],
        qb: &[f64],
        wa: &WorldSpheres,
        wb: &WorldSpheres,
        out: &mut Sweep,
    ) {
        for v in [
            &mut out.reach,
            &mut out.turn,
            &mut out.bend_reach,
            &mut out.bend_turn,
            &mut out.bound,
            &mut out.sphere,
        ] {
            v.clear();
        }
        let (mut reach, mut turn, mut bend_reach, mut bend_turn) = (0.0, 0.0, 0.0, 0.0);
        for (k, j) in self.joints.iter().enumerate() {
            // Out to joint k's origin every revolute joint before it gains this arm (a
            // prismatic joint's own travel on the segment included).
            let travel = match j.kind {
                JointKind::Revolute => 0.0,
                JointKind::Prismatic => qa[k].abs().max(qb[k].abs()),
            };
            let arm = j.origin.translation.vector.norm() + travel;
            reach += turn * arm;
            bend_reach += bend_turn * arm;
            let dq = (qb[k] - qa[k]).abs();
            match j.kind {
                JointKind::Revolute => {
                    bend_turn += dq * (3.0 * turn + dq);
                    turn += dq;
                }
                JointKind::Prismatic => {
                    reach += dq;
                    bend_reach += 2.0 * dq * turn;
                }
            }
            out.reach.push(reach);
            out.turn.push(turn);
            out.bend_reach.push(bend_reach);
            out.bend_turn.push(bend_turn);
        }
        let m = &self.spheres;
        for (l, link) in self.links.iter().enumerate() {
            let moved = (wb.bounds[l] - wa.bounds[l]).norm();
            // Any point within the bounding sphere: its centre's move plus the chord the
            // link's turn θ sweeps at that radius (2 sin(θ/2) is twice the norm of the
            // relative quaternion's vector part).
            let chord = link.joint.map_or(0.0, |k| {
                let turn = wa.frames[k].rotation.inverse() * wb.frames[k].rotation;
                2.0 * m.bound_radius[l] * turn.quaternion().vector().norm()
            });
            out.bound.push(out.rate(link.joint, m.lever(l), moved));
            out.sphere
                .push(out.rate(link.joint, m.lever(l), moved + chord));
        }
    }

    /// The farthest (m) a point of the ball (`centre` in the TCP frame, `radius`) that
    /// moves `end_move` from one end of the segment of `sweep` to the other (at most)
    /// moves over it.
    pub fn tip_rate(&self, sweep: &Sweep, centre: &Point3<f64>, radius: f64, end_move: f64) -> f64 {
        let tip = &self.links[self.links.len() - 1];
        sweep.rate(
            tip.joint,
            (tip.offset * centre).coords.norm() + radius,
            end_move,
        )
    }

    /// The share of the segment of `sweep` — from the configuration of `world`, which
    /// lies on it — over which [`Robot::self_collides`], [`Robot::hits_table`] and
    /// [`Robot::hits_object`] (the same arguments) certainly find nothing, up to `cap`:
    /// the least, over the self-collision pairs, the links and the table, and the links
    /// and the object's bounding box ([`SdfGrid::box_gap_within`]), of the margin between
    /// them over how far the segment can close it. 0 where some margin is not positive,
    /// which certifies nothing (the checks may still pass). Margins that cover `cap` are
    /// told by squared distances, as the checks tell theirs.
    #[allow(clippy::too_many_arguments)]
    pub fn clearance(
        &self,
        world: &mut WorldSpheres,
        table_height: f64,
        object_pose: &Pose,
        grid: &SdfGrid,
        skip_link: Option<usize>,
        sweep: &Sweep,
        cap: f64,
    ) -> f64 {
        let m = &self.spheres;
        let mut share = cap;
        // Balls `reach` apart (centre to centre `d2` squared) that close at `rate`.
        let apart = |d2: f64, reach: f64, rate: f64, share: f64| {
            let need = reach + share * rate + CLEARANCE_MARGIN;
            if d2 >= need * need {
                share
            } else {
                share.min(collision::share(d2.sqrt() - reach, rate))
            }
        };
        for &(a, b) in &m.pairs {
            let reach = m.bound_radius[a] + m.bound_radius[b];
            let d2 = (world.bounds[a] - world.bounds[b]).norm_squared();
            share = if d2 > reach * reach {
                apart(d2, reach, sweep.bound[a] + sweep.bound[b], share)
            } else {
                self.place(world, a);
                self.place(world, b);
                let rate = sweep.sphere[a] + sweep.sphere[b];
                let mut s = share;
                for i in m.range(a) {
                    for k in m.range(b) {
                        let d2 = (world.centers[i] - world.centers[k]).norm_squared();
                        s = apart(d2, m.radius[i] + m.radius[k], rate, s);
                    }
                }
                s
            };
            if share <= 0.0 {
                return 0.0;
            }
        }
        let to_object = object_pose.inverse();
        // A ball's margin over the table and its share.
        let above = |z: f64, r: f64, rate: f64, share: f64| {
            share.min(collision::share(z - r - table_height, rate))
        };
        // A ball (object frame) clear of the object's box by its share, else its margin.
        let off = |p: &Point3<f64>, r: f64, rate: f64, share: f64| {
            grid.box_gap_within(p, r, r + share * rate + CLEARANCE_MARGIN)
                .map_or(share, |g| share.min(collision::share(g, rate)))
        };
        for l in self.checked(skip_link) {
            let (rb, bound) = (m.bound_radius[l], world.bounds[l]);
            if self.links[l].joint.is_some() {
                share = if bound.z - rb > table_height + BOUND_MARGIN {
                    above(bound.z, rb + BOUND_MARGIN, sweep.bound[l], share)
                } else {
                    self.place(world, l);
                    m.range(l).fold(share, |s, i| {
                        above(world.centers[i].z, m.radius[i], sweep.sphere[l], s)
                    })
                };
            }
            let b = to_object * bound;
            share = if grid.box_clear(&b, rb + BOUND_MARGIN) {
                off(&b, rb + BOUND_MARGIN, sweep.bound[l], share)
            } else {
                self.place(world, l);
                m.range(l).fold(share, |s, i| {
                    off(
                        &(to_object * world.centers[i]),
                        m.radius[i],
                        sweep.sphere[l],
                        s,
                    )
                })
            };
            if share <= 0.0 {
                return 0.0;
            }
        }
        share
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every ball of `robot` at `q`, a share `t` along the segment of `sweep` from the
    /// configuration of `wa`, has moved at most `t` of its bound.
    fn within_bounds(
        robot: &Robot,
        q: &[f64],
        wa: &WorldSpheres,
        sweep: &Sweep,
        t: f64,
        wt: &mut WorldSpheres,
    ) {
        robot.world_spheres(q, wt);
        for l in 0..robot.links.len() {
            let moved = (wt.bounds[l] - wa.bounds[l]).norm();
            assert!(moved <= sweep.bound[l] * t + 1e-12, "{l}: {moved} {t}");
            for i in robot.spheres.range(l) {
                let moved = (wt.centers[i] - wa.centers[i]).norm();
                assert!(moved <= sweep.sphere[l] * t + 1e-12, "{l}: {moved} {t}");
            }
        }
    }

    #[test]
    fn a_sweep_bounds_every_ball_and_a_clearance_certifies_the_checks() {
        // Random segments of the Panda's joint space as long as densification's dense
        // steps (up to 0.03 rad a joint), the table from below the base to above it and the object about a
        // random sphere, as in the checks' own test but farther off: every ball moves
        // at most its share of its bound, and every configuration within a clearance's
        // share is clear by all three checks.
        let robot = Robot::panda();
        let object = nmf_core::Object::builtin("box_a").unwrap();
        let grid = SdfGrid::build(&object, 0.004, 0.05).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut wa, mut wb, mut wt) = Default::default();
        let mut sweep = Sweep::default();
        let (mut certified, mut samples) = (0, 0);
        for n in 0..2000 {
            let qa = robot.random_configuration(&mut rng);
            let qb: Vec<f64> = qa
                .iter()
                .map(|a| a + rng.random_range(-0.03..0.03))
                .collect();
            robot.world_spheres(&qa, &mut wa);
            robot.world_spheres(&qb, &mut wb);
            robot.sweep(&qa, &qb, &wa, &wb, &mut sweep);
            let table = rng.random_range(-0.2..0.4);
            let c = wa.centers();
            let near = c[rng.random_range(0..c.len())].coords;
            let offset = Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
            );
            let pose = Pose::from_parts(
                (near + offset).into(),
                UnitQuaternion::from_euler_angles(rng.random(), rng.random(), rng.random()),
            );
            let skip = (n % 2 == 0).then_some(robot.links.len() - 1);
            let share = robot.clearance(&mut wa, table, &pose, &grid, skip, &sweep, 1.0);
            assert!((0.0..=1.0).contains(&share));
            for k in 1..=10 {
                let t = k as f64 / 10.0;
                let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + (b - a) * t).collect();
                within_bounds(&robot, &q, &wa, &sweep, t, &mut wt);
                samples += 1;
                if t < share {
                    certified += 1;
                    robot.world_frames(&q, &mut wt);
                    assert!(!robot.self_collides(&mut wt), "{q:?}");
                    assert!(!robot.hits_table(&mut wt, table, skip), "{q:?}");
                    assert!(!robot.hits_object(&mut wt, &pose, &grid, skip), "{q:?}");
                }
            }
        }
        // The clearance certifies a good part of the samples, not all of them.
        assert!(
            certified > samples / 10 && certified < samples * 9 / 10,
            "{certified} of {samples}"
        );
    }

    /// A turn, a slide and two more turns, with spheres past each joint.
    const SLIDER: &str = r#"<robot name="slider">
      <link name="base"/>
      <link name="l1"><collision><origin xyz="0.1 0 0"/><geometry><sphere radius="0.03"/></geometry></collision></link>
      <link name="l2"><collision><origin xyz="0 0.1 0"/><geometry><sphere radius="0.02"/></geometry></collision></link>
      <link name="l3"><collision><origin xyz="0.2 0 0.05"/><geometry><sphere radius="0.04"/></geometry></collision></link>
      <link name="l4"><collision><origin xyz="0 0 0.15"/><geometry><sphere radius="0.02"/></geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
        <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/><axis xyz="1 0 0"/><limit lower="-0.4" upper="0.4" velocity="1" effort="1"/></joint>
      <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
        <origin xyz="0 0.2 0" rpy="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
        <origin xyz="0.25 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
    </robot>"#;

    #[test]
    fn a_sweep_bounds_every_ball_of_an_arm_with_a_slide() {
        // Segments long and short, the slide among the turns: every ball moves at most its
        // share of its bound, and the path's bound is the tighter one on short segments.
        let robot = Robot::from_urdf_str(SLIDER, "slider.urdf", None).unwrap();
        let m = robot.spheres();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (mut wa, mut wb, mut wt) = Default::default();
        let mut sweep = Sweep::default();
        let mut tighter = 0;
        for n in 0..3000 {
            let qa = robot.random_configuration(&mut rng);
            let step = if n % 2 == 0 { 0.03 } else { 0.5 };
            let qb: Vec<f64> = qa
                .iter()
                .map(|a| a + rng.random_range(-step..step))
                .collect();
            robot.world_spheres(&qa, &mut wa);
            robot.world_spheres(&qb, &mut wb);
            robot.sweep(&qa, &qb, &wa, &wb, &mut sweep);
            for k in 1..=20 {
                let t = k as f64 / 20.0;
                let q: Vec<f64> = qa.iter().zip(&qb).map(|(a, b)| a + (b - a) * t).collect();
                within_bounds(&robot, &q, &wa, &sweep, t, &mut wt);
            }
            let l = robot.links.len() - 1;
            let chain = sweep.reach[3] + sweep.turn[3] * m.lever(l);
            tighter += usize::from(sweep.bound[l] < chain * 0.999);
        }
        assert!(tighter > 1000, "{tighter}");
    }
}
