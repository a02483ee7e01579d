//! Loading a serial chain from URDF (urdf-rs). Fixed joints are folded into the next
//! movable joint, and every movable joint is re-expressed in a frame whose z axis is its
//! axis, so kinematics only ever rotates about (or slides along) z.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use nmf_core::Pose;
use nmf_core::spheres::{Sphere, cover_box, cover_cylinder};

use crate::collision::{SphereModel, WorldSpheres};
use crate::{Error, Result};

/// The Franka Panda with the Franka hand (see the comments in the file for where each
/// figure comes from). Its tip is `nmf_tcp`, the grasp centre of nmf's gripper frame.
pub const PANDA_URDF: &str = include_str!("../assets/panda.urdf");

/// The Panda's joint acceleration limits (Franka's datasheet ddq_max, rad/s²); the URDF
/// has no field for them.
pub const PANDA_ACCELERATION_LIMITS: [f64; 7] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];

/// The Panda's "ready" configuration (franka_ros): arm up, hand pointing down.
pub const PANDA_HOME: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis (URDF revolute, or continuous with infinite limits).
    Revolute,
    /// Translation along the joint axis.
    Prismatic,
}

/// A movable joint of the chain.
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Position limits (rad or m); ±∞ for a continuous joint.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit (rad/s or m/s) from the URDF.
    pub velocity: f64,
    /// This joint's z-aligned frame relative to the previous joint's (after its motion),
    /// or to the base for the first joint.
    pub(crate) origin: Pose,
}

/// A link of the chain, riding on the frame of a movable joint.
#[derive(Clone, Debug)]
pub struct Link {
    pub name: String,
    /// Index of the movable joint that moves this link; `None` for links fixed to the base.
    pub(crate) joint: Option<usize>,
    /// The link frame relative to that joint's frame (or the base).
    pub(crate) offset: Pose,
}

impl Link {
    /// Index of the movable joint that moves this link; `None` for links fixed to the base.
    pub fn joint(&self) -> Option<usize> {
        self.joint
    }
}

/// A serial-chain robot.
#[derive(Clone, Debug)]
pub struct Robot {
    name: String,
    pub(crate) joints: Vec<Joint>,
    pub(crate) links: Vec<Link>,
    pub(crate) base: Pose,
    pub(crate) spheres: SphereModel,
    home: Vec<f64>,
    warnings: Vec<String>,
}

impl Robot {
    /// The built-in Panda, with nmf-core's open-gripper spheres on `nmf_gripper`.
    pub fn panda() -> Robot {
        let mut robot = Robot::from_urdf_str(PANDA_URDF, "panda.urdf (built-in)", Some("nmf_tcp"))
            .expect("the built-in Panda URDF is valid");
        let gripper = nmf_core::Gripper::default();
        robot
            .attach_spheres("nmf_gripper", gripper.spheres())
            .expect("the built-in Panda has nmf_gripper");
        robot.home = PANDA_HOME.to_vec();
        robot
    }

    /// Loads a URDF file; `tip` names the last link of the chain (needed when the tree
    /// branches). Mesh collision geometry is read as [`MeshPaths::for_urdf`] finds it.
    pub fn from_urdf_file(path: &Path, tip: Option<&str>) -> Result<Robot> {
        Robot::from_urdf_file_in(path, tip, &MeshPaths::for_urdf(path, &[]))
    }

    /// [`Robot::from_urdf_file`] with the mesh files found through `meshes`.
    pub fn from_urdf_file_in(path: &Path, tip: Option<&str>, meshes: &MeshPaths) -> Result<Robot> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            source_name: name.clone(),
            source,
        })?;
        let urdf = urdf_rs::read_from_string(&text).map_err(|source| Error::Malformed {
            source_name: name.clone(),
            source,
        })?;
        build(&urdf, &name, tip, meshes)
    }

    /// Parses URDF text; `source_name` is used in messages. Mesh files can only be found
    /// by an absolute path or through `ROS_PACKAGE_PATH` (there is no file to be relative
    /// to).
    pub fn from_urdf_str(text: &str, source_name: &str, tip: Option<&str>) -> Result<Robot> {
        let urdf = urdf_rs::read_from_string(text).map_err(|source| Error::Malformed {
            source_name: source_name.to_string(),
            source,
        })?;
        build(
            &urdf,
            source_name,
            tip,
            &MeshPaths::default().with_ros_package_path(),
        )
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of movable joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The movable joints in chain order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The links of the chain from the root to the tip.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Name of the tip link, whose frame is the TCP.
    pub fn tip(&self) -> &str {
        &self.links[self.links.len() - 1].name
    }

    /// Pose of the robot base (the URDF root) in the world frame.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    pub fn set_base(&mut self, base: Pose) {
        self.base = base;
    }

    /// The default seed of IK and start of motions: the Panda's ready pose for the
    /// built-in robot, the middle of each joint's range (0 if unlimited) otherwise.
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// What loading skipped or doubted (unsupported collision geometry, ignored branches).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Adds collision spheres (in the link's frame) to a link and recomputes the
    /// self-collision pairs.
    pub fn attach_spheres(&mut self, link: &str, spheres: &[Sphere]) -> Result<()> {
        let i = self
            .link_index(link)
            .ok_or_else(|| Error::param("link", format!("no link named {link:?} in the chain")))?;
        let mut per_link = self.spheres.per_link_local();
        per_link[i].extend_from_slice(spheres);
        self.spheres = SphereModel::new(&self.links, per_link);
        self.drop_pairs_touching_at_home();
        Ok(())
    }

    /// Mounts the Franka hand on the tip link at `mount` (the gripper frame in the tip
    /// link's frame, e.g. a flange adapter): adds the links `nmf_gripper` (carrying
    /// `gripper`'s collision spheres) and `nmf_tcp` (the TCP, [`nmf_core::Gripper::tcp`]
    /// along it), which becomes the tip, as the built-in Panda has them.
    pub fn mount_gripper(&mut self, mount: Pose, gripper: &nmf_core::Gripper) -> Result<()> {
        if self.link_index("nmf_gripper").is_some() {
            return Err(Error::param(
                "gripper mount",
                "the chain already has an nmf_gripper link",
            ));
        }
        let tip = self.links[self.links.len() - 1].clone();
        let hand = Link {
            name: "nmf_gripper".into(),
            joint: tip.joint,
            offset: tip.offset * mount,
        };
        let tcp = Link {
            name: "nmf_tcp".into(),
            joint: tip.joint,
            offset: hand.offset * nmf_core::Gripper::tcp(),
        };
        let mut per_link = self.spheres.per_link_local();
        per_link.push(gripper.spheres().to_vec());
        per_link.push(Vec::new());
        self.links.push(hand);
        self.links.push(tcp);
        self.spheres = SphereModel::new(&self.links, per_link);
        self.drop_pairs_touching_at_home();
        Ok(())
    }

    /// Link pairs whose spheres already overlap at the home configuration touch by
    /// design (a covering of mesh geometry is wider than the mesh, and two links one
    /// short link apart then meet at every configuration), so they are not checked for
    /// self-collision, as a robot's description disables its "default" collisions; a
    /// warning names them.
    fn drop_pairs_touching_at_home(&mut self) {
        let mut world = WorldSpheres::default();
        self.world_spheres(&self.home.clone(), &mut world);
        let dropped = self.spheres.drop_pairs(|m, a, b| m.overlap(&world, a, b));
        if !dropped.is_empty() {
            let names: Vec<String> = dropped
                .iter()
                .map(|&(a, b)| format!("{}–{}", self.links[a].name, self.links[b].name))
                .collect();
            self.warnings.push(format!(
                "link pairs touching at the home configuration are not checked for self-collision: {}",
                names.join(", ")
            ));
        }
    }

    /// An upper bound of the TCP's distance from the base origin (m): the chain's offsets
    /// and prismatic travels laid end to end, however the joints turn.
    pub fn reach(&self) -> f64 {
        let chain: f64 = self
            .joints
            .iter()
            .map(|j| {
                let travel = match j.kind {
                    JointKind::Revolute => 0.0,
                    JointKind::Prismatic => j.lower.abs().max(j.upper.abs()),
                };
                j.origin.translation.vector.norm() + travel
            })
            .sum();
        chain
            + self.links[self.links.len() - 1]
                .offset
                .translation
                .vector
                .norm()
    }

    /// Whether every joint value is finite and within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.joints)
                .all(|(v, j)| v.is_finite() && *v >= j.lower && *v <= j.upper)
    }

    /// Checks the length and finiteness of a configuration.
    pub fn check_configuration(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(Error::param(
                "configuration",
                format!(
                    "{} values given, the robot has {} joints",
                    q.len(),
                    self.dof()
                ),
            ));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::param(
                "configuration",
                format!("joint {} ({}) is not finite", i + 1, self.joints[i].name),
            ));
        }
        Ok(())
    }

    /// Clamps a configuration into the joint limits.
    pub fn clamp(&self, q: &mut [f64]) {
        for (v, j) in q.iter_mut().zip(&self.joints) {
            *v = v.clamp(j.lower, j.upper);
        }
    }
}

/// Collision spheres one URDF geometry may expand to: a thin cylinder or a flat box
/// needs many, and a few thousand already make every collision check slow; past this
/// the geometry is an error, not an allocation that aborts.
pub const MAX_SPHERES_PER_GEOMETRY: usize = 4096;

/// The largest offset (m) of a URDF origin on any axis: past it the chain's lengths
/// overflow the kinematics' arithmetic (1e300 squared is infinite), and no arm is a
/// kilometre long.
pub const MAX_OFFSET: f64 = 1000.0;

/// An origin as a pose; `what` names its element in the error when a number is not
/// finite.
fn pose_of(o: &urdf_rs::Pose, src: &str, what: &str) -> Result<Pose> {
    if let Some(v) = o.xyz.iter().chain(o.rpy.iter()).find(|v| !v.is_finite()) {
        return Err(Error::urdf(
            src,
            format!("{what}: origin has a value that is not finite ({v})"),
        ));
    }
    if let Some(v) = o.xyz.iter().find(|v| v.abs() > MAX_OFFSET) {
        return Err(Error::urdf(
            src,
            format!("{what}: origin offset {v} m is beyond ±{MAX_OFFSET} m; is it in metres?"),
        ));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
        UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
    ))
}

/// A geometry size that must be finite and positive.
fn size(value: f64, src: &str, what: &str) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::urdf(
            src,
            format!("{what} must be finite and positive, not {value}"),
        ))
    }
}

/// Where the mesh files a URDF names are found: a relative path against `base` (the
/// URDF's directory), `package://NAME/PATH` in a directory of `packages` that is the
/// package `NAME` or holds it, else in the nearest directory above `base` called `NAME`
/// (a package's URDF usually lives inside it); `file://` and absolute paths as they are.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshPaths {
    pub base: Option<PathBuf>,
    pub packages: Vec<PathBuf>,
}

impl MeshPaths {
    /// For the URDF file at `urdf`: its directory, then `packages`, then the directories
    /// of `ROS_PACKAGE_PATH`.
    pub fn for_urdf(urdf: &Path, packages: &[PathBuf]) -> MeshPaths {
        MeshPaths {
            base: urdf.parent().map(Path::to_path_buf),
            packages: packages.to_vec(),
        }
        .with_ros_package_path()
    }

    /// Adds the directories of the `ROS_PACKAGE_PATH` environment variable.
    pub fn with_ros_package_path(mut self) -> MeshPaths {
        if let Some(v) = std::env::var_os("ROS_PACKAGE_PATH") {
            self.packages.extend(std::env::split_paths(&v));
        }
        self
    }

    /// The file `filename` (as the URDF writes it) names, or an error saying where it
    /// was looked for.
    pub fn resolve(&self, filename: &str) -> std::result::Result<PathBuf, String> {
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, path) = rest.split_once('/').unwrap_or((rest, ""));
            let named = |d: &Path| d.file_name().is_some_and(|n| n == package);
            let candidates = self
                .packages
                .iter()
                .flat_map(|d| [d.clone(), d.join(package)])
                .chain(
                    self.base
                        .iter()
                        .flat_map(|b| b.ancestors().map(Path::to_path_buf)),
                )
                .filter(|d| named(d));
            for dir in candidates {
                let file = dir.join(path);
                if file.is_file() {
                    return Ok(file);
                }
            }
            return Err(format!(
                "package {package:?} not found (looked above the URDF's directory and in {:?}; add the directory that holds it to `[robot] packages`, or to ROS_PACKAGE_PATH)",
                self.packages
            ));
        }
        let path = Path::new(filename.strip_prefix("file://").unwrap_or(filename));
        let file = match (&self.base, path.is_absolute()) {
            (_, true) => path.to_path_buf(),
            (Some(b), false) => b.join(path),
            (None, false) => {
                return Err("a relative mesh path in a URDF given as text (no directory to resolve it against)".into());
            }
        };
        if file.is_file() {
            Ok(file)
        } else {
            Err(format!("{} does not exist", file.display()))
        }
    }
}

/// Cells per longest side of a mesh's box when it is covered by spheres: each cell is
/// ≤ 1/6 of the link's size, so the covering is at most half a cell's diagonal (~14 % of
/// the size) wider than the mesh, with at most 216 spheres.
const MESH_CELLS: f64 = 6.0;

/// Spheres (link frame) that contain the mesh at `path`, scaled by `scale` and placed at
/// `pose`: the mesh's box is cut into near-cubic cells, and every cell whose centre is
/// inside the mesh or within half the cell's diagonal of its surface — every cell that
/// holds a point of the solid — gets its circumscribed sphere.
fn mesh_spheres(path: &Path, scale: [f64; 3], pose: &Pose) -> nmf_core::Result<Vec<Sphere>> {
    let raw = nmf_core::Object::load(path, 1.0)?;
    let vertices = raw
        .vertices()
        .iter()
        .map(|p| nalgebra::Point3::new(p.x * scale[0], p.y * scale[1], p.z * scale[2]))
        .collect();
    let mesh = nmf_core::Object::from_triangles(
        &path.display().to_string(),
        vertices,
        raw.triangles().to_vec(),
    )?;
    let (lo, hi) = mesh.bounds();
    let extent = hi - lo;
    let cell = extent.max() / MESH_CELLS;
    let n = extent.map(|e| (e / cell).ceil().max(1.0) as usize);
    let step = extent.component_div(&n.map(|k| k as f64));
    let radius = step.norm() / 2.0;
    let mut out = Vec::new();
    for i in 0..n.x {
        for j in 0..n.y {
            for k in 0..n.z {
                let c = lo
                    + step.component_mul(&Vector3::new(
                        i as f64 + 0.5,
                        j as f64 + 0.5,
                        k as f64 + 0.5,
                    ));
                if mesh.signed_distance(&c) <= radius {
                    out.push(Sphere {
                        center: (pose * c).coords.into(),
                        radius,
                    });
                }
            }
        }
    }
    Ok(out)
}

fn build(urdf: &urdf_rs::Robot, src: &str, tip: Option<&str>, meshes: &MeshPaths) -> Result<Robot> {
    if urdf.links.is_empty() {
        return Err(Error::urdf(src, "the URDF has no links"));
    }
    let link_names: HashSet<&str> = urdf.links.iter().map(|l| l.name.as_str()).collect();
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    let mut children: HashMap<&str, Vec<&str>> = HashMap::new();
    for j in &urdf.joints {
        for end in [&j.parent.link, &j.child.link] {
            if !link_names.contains(end.as_str()) {
                return Err(Error::urdf(
                    src,
                    format!("joint {:?} refers to a missing link {:?}", j.name, end),
                ));
            }
        }
        if parent_joint.insert(&j.child.link, j).is_some() {
            return Err(Error::urdf(
                src,
                format!("link {:?} is the child of two joints", j.child.link),
            ));
        }
        children
            .entry(&j.parent.link)
            .or_default()
            .push(&j.child.link);
    }
    let roots: Vec<&str> = urdf
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !parent_joint.contains_key(n))
        .collect();
    if roots.len() != 1 {
        return Err(Error::urdf(
            src,
            format!("expected one root link, found {}: {roots:?}", roots.len()),
        ));
    }
    let tip = match tip {
        Some(t) if link_names.contains(t) => t,
        Some(t) => {
            return Err(Error::urdf(
                src,
                format!("tip link {t:?} is not in the URDF"),
            ));
        }
        None => {
            let leaves: Vec<&str> = urdf
                .links
                .iter()
                .map(|l| l.name.as_str())
                .filter(|n| !children.contains_key(n))
                .collect();
            if leaves.len() != 1 {
                return Err(Error::urdf(
                    src,
                    format!("the chain branches; name the tip link (one of {leaves:?})"),
                ));
            }
            leaves[0]
        }
    };
    // Walk up from the tip to the root (cycles are impossible: one parent each, one root,
    // but guard the walk anyway).
    let mut path = Vec::new();
    let mut at = tip;
    while let Some(j) = parent_joint.get(at) {
        path.push(*j);
        at = &j.parent.link;
        if path.len() > urdf.joints.len() {
            return Err(Error::urdf(src, "the joints form a cycle"));
        }
    }
    path.reverse();

    let geometry: HashMap<&str, &urdf_rs::Link> =
        urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut warnings = Vec::new();
    let mut joints = Vec::new();
    let mut links = vec![Link {
        name: at.to_string(),
        joint: None,
        offset: Pose::identity(),
    }];
    let mut current: Option<usize> = None;
    let mut acc = Pose::identity();
    for j in &path {
        let origin = pose_of(&j.origin, src, &format!("joint {:?}", j.name))?;
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                Some(JointKind::Revolute)
            }
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            ref other => {
                return Err(Error::urdf(
                    src,
                    format!(
                        "joint {:?} has unsupported type {other:?} (serial chains of revolute, continuous, prismatic and fixed joints only)",
                        j.name
                    ),
                ));
            }
        };
        match kind {
            None => acc *= origin,
            Some(kind) => {
                let axis = Vector3::from(j.axis.xyz.0);
                let n = axis.norm();
                if !(n.is_finite() && n > 1e-9) {
                    return Err(Error::urdf(
                        src,
                        format!("joint {:?} has a zero axis", j.name),
                    ));
                }
                let axis = axis / n;
                let align =
                    UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                let (lower, upper) = if j.joint_type == urdf_rs::JointType::Continuous {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    (j.limit.lower, j.limit.upper)
                };
                let continuous = j.joint_type == urdf_rs::JointType::Continuous;
                let ordered = lower.is_finite() && upper.is_finite() && lower <= upper;
                if !continuous && !ordered {
                    return Err(Error::urdf(
                        src,
                        format!("joint {:?} has invalid limits {lower} .. {upper}", j.name),
                    ));
                }
                // Past these the home (the middle of the range) and the kinematics'
                // arithmetic lose all precision; an unlimited rotation is a continuous
                // joint.
                if !continuous && lower.abs().max(upper.abs()) > MAX_OFFSET {
                    return Err(Error::urdf(
                        src,
                        format!(
                            "joint {:?} has limits {lower} .. {upper}, beyond ±{MAX_OFFSET} (an unlimited revolute joint is type=\"continuous\")",
                            j.name
                        ),
                    ));
                }
                let velocity = j.limit.velocity;
                if !(velocity.is_finite() && velocity > 0.0) {
                    return Err(Error::urdf(
                        src,
                        format!(
                            "joint {:?} has velocity limit {velocity}; a movable joint needs a finite, positive one",
                            j.name
                        ),
                    ));
                }
                joints.push(Joint {
                    name: j.name.clone(),
                    kind,
                    lower,
                    upper,
                    velocity,
                    origin: acc * origin * Isometry3::from_parts(Translation3::identity(), align),
                });
                current = Some(joints.len() - 1);
                acc = Isometry3::from_parts(Translation3::identity(), align.inverse());
            }
        }
        links.push(Link {
            name: j.child.link.clone(),
            joint: current,
            offset: acc,
        });
    }
    if joints.is_empty() {
        return Err(Error::urdf(
            src,
            format!("the chain from {at:?} to {tip:?} has no movable joint"),
        ));
    }
    let in_chain: HashSet<&str> = links.iter().map(|l| l.name.as_str()).collect();
    let off_chain = urdf
        .links
        .iter()
        .filter(|l| !in_chain.contains(l.name.as_str()))
        .count();
    if off_chain > 0 {
        warnings.push(format!(
            "{off_chain} links off the chain to {tip:?} are ignored"
        ));
    }
    let per_link = links
        .iter()
        .map(|l| link_spheres(geometry[l.name.as_str()], src, meshes))
        .collect::<Result<_>>()?;
    let spheres = SphereModel::new(&links, per_link);
    let home = joints
        .iter()
        .map(|j| {
            if j.lower.is_finite() {
                (j.lower + j.upper) / 2.0
            } else {
                0.0
            }
        })
        .collect();
    let mut robot = Robot {
        name: urdf.name.clone(),
        joints,
        links,
        base: Pose::identity(),
        spheres,
        home,
        warnings,
    };
    robot.drop_pairs_touching_at_home();
    Ok(robot)
}

/// Collision spheres of a link (link frame) from its URDF collision geometry: spheres as
/// they are, cylinders and capsules by [`cover_cylinder`], boxes by [`cover_box`] in
/// near-cubic cells, meshes (OBJ, STL or COLLADA, found through `meshes`) by
/// [`mesh_spheres`].
/// Sizes must be finite and positive, and a geometry may need at most
/// [`MAX_SPHERES_PER_GEOMETRY`] spheres.
fn link_spheres(link: &urdf_rs::Link, src: &str, meshes: &MeshPaths) -> Result<Vec<Sphere>> {
    let mut out = Vec::new();
    for (k, c) in link.collision.iter().enumerate() {
        let what = format!("link {:?} collision {}", link.name, k + 1);
        let pose = pose_of(&c.origin, src, &what)?;
        let count = |n: f64| {
            if n <= MAX_SPHERES_PER_GEOMETRY as f64 {
                Ok(())
            } else {
                Err(Error::urdf(
                    src,
                    format!(
                        "{what}: the geometry would take {n:.3e} collision spheres (at most {MAX_SPHERES_PER_GEOMETRY}); is its size in metres?"
                    ),
                ))
            }
        };
        match &c.geometry {
            urdf_rs::Geometry::Sphere { radius } => out.push(Sphere {
                center: pose.translation.vector.into(),
                radius: size(*radius, src, &format!("{what}: sphere radius"))?,
            }),
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                let r = size(*radius, src, &format!("{what}: radius"))?;
                let l = size(*length, src, &format!("{what}: length"))?;
                count((l / r).ceil() + 2.0)?;
                out.extend(cover_cylinder(r, l, &pose));
                if matches!(c.geometry, urdf_rs::Geometry::Capsule { .. }) {
                    for z in [-l / 2.0, l / 2.0] {
                        out.push(Sphere {
                            center: (pose * nalgebra::Point3::new(0.0, 0.0, z)).coords.into(),
                            radius: r,
                        });
                    }
                }
            }
            urdf_rs::Geometry::Box { size: extent } => {
                for (axis, s) in ["x", "y", "z"].iter().zip(extent.iter()) {
                    size(*s, src, &format!("{what}: box size in {axis}"))?;
                }
                let smallest = extent
                    .iter()
                    .cloned()
                    .fold(f64::INFINITY, f64::min)
                    .max(1e-3);
                let cells = extent.0.map(|s| (s / smallest).round().max(1.0));
                count(cells.iter().product())?;
                out.extend(cover_box(
                    extent.0.map(|s| s / 2.0),
                    &pose,
                    cells.map(|n| n as usize),
                ));
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.as_ref().map_or([1.0; 3], |s| s.0);
                for (axis, s) in ["x", "y", "z"].iter().zip(scale) {
                    size(s, src, &format!("{what}: mesh scale in {axis}"))?;
                }
                let path = meshes
                    .resolve(filename)
                    .map_err(|m| Error::urdf(src, format!("{what}: mesh {filename:?}: {m}")))?;
                out.extend(
                    mesh_spheres(&path, scale, &pose).map_err(|source| Error::Mesh {
                        source_name: src.to_string(),
                        what: what.clone(),
                        source,
                    })?,
                );
            }
        }
    }
    Ok(out)
}
