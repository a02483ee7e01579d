//! RRT (with goal bias) and RRT-Connect in SE(3) for the free-flying gripper, under the
//! keypoint metric, with lerp + slerp edges and path shortcutting. Defaults follow OMPL
//! scaled to the workspace: range 0.2 × extent, goal bias 0.05, motion checks every
//! 1 % of the extent.

use nmf_core::check::{self, OutOfRange};
use nmf_core::gripper::KEYPOINTS;
use nmf_core::se3::interpolate;
use nmf_core::{Pose, step_length};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::Scene;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerKind {
    /// RRT with goal bias (the paper's planner).
    Rrt,
    /// Bidirectional RRT-Connect.
    RrtConnect,
}

/// Planner settings; distances in the keypoint metric (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// "rrt-connect" (default: bidirectional, with shortcutting) or "rrt" (the paper's,
    /// with goal bias; set shortcut_attempts = 0 for the paper's unshortened paths).
    pub planner: PlannerKind,
    /// Longest tree edge as a fraction of the space's extent (OMPL: 0.2). Distances are the
    /// mean keypoint distance.
    pub range: f64,
    /// Probability of sampling the goal, RRT only (OMPL: 0.05).
    pub goal_bias: f64,
    /// Motion-check spacing as a fraction of the extent (OMPL: 0.01).
    pub resolution: f64,
    /// Samples before a query fails.
    pub max_iterations: usize,
    /// Random shortcut attempts on each path (0: no shortcutting).
    pub shortcut_attempts: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            planner: PlannerKind::RrtConnect,
            range: 0.2,
            goal_bias: 0.05,
            resolution: 0.01,
            max_iterations: 5000,
            shortcut_attempts: 50,
        }
    }
}

impl PlannerConfig {
    /// Checks every value's range ([`plan`] takes a checked configuration: a zero
    /// resolution would never finish an edge).
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::real(
            "planner.range",
            self.range,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        check::real(
            "planner.goal_bias",
            self.goal_bias,
            |v| (0.0..=1.0).contains(&v),
            "0 ..= 1",
        )?;
        check::real(
            "planner.resolution",
            self.resolution,
            |v| v > 0.0 && v <= 0.1,
            "(0, 0.1]",
        )?;
        check::count(
            "planner.max_iterations",
            self.max_iterations,
            1,
            100_000_000,
        )?;
        check::count(
            "planner.shortcut_attempts",
            self.shortcut_attempts,
            0,
            1_000_000,
        )
    }
}

/// A collision-free path from start to goal.
#[derive(Clone, Debug)]
pub struct PlannedPath {
    /// Waypoints, start first, goal last (world frame).
    pub poses: Vec<Pose>,
    /// Validity checks spent (planning and shortcutting).
    pub checks: usize,
    /// Samples drawn.
    pub iterations: usize,
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PlanFailure {
    #[error("the start pose is in collision or out of bounds")]
    InvalidStart,
    #[error("the goal pose is in collision or out of bounds")]
    InvalidGoal,
    #[error("no path within {0} iterations")]
    Exhausted(usize),
    /// The planner's configuration is out of range ([`PlannerConfig::validate`]).
    #[error(transparent)]
    Config(#[from] OutOfRange),
}

/// Keypoint coordinates of a pose, the nearest-neighbour coordinates (Euclidean distance
/// in these 18 numbers orders poses almost as the keypoint metric does and is cheap).
fn keypoints(p: &Pose) -> [f64; 18] {
    let mut out = [0.0; 18];
    for (k, kp) in KEYPOINTS.iter().enumerate() {
        let q = p * nalgebra::Point3::from(*kp);
        out[3 * k..3 * k + 3].copy_from_slice(&[q.x, q.y, q.z]);
    }
    out
}

struct Tree {
    poses: Vec<Pose>,
    keys: Vec<[f64; 18]>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: Pose) -> Tree {
        Tree {
            keys: vec![keypoints(&root)],
            poses: vec![root],
            parent: vec![usize::MAX],
        }
    }

    fn add(&mut self, pose: Pose, parent: usize) -> usize {
        self.keys.push(keypoints(&pose));
        self.poses.push(pose);
        self.parent.push(parent);
        self.poses.len() - 1
    }

    /// Nearest node by a linear scan: trees of one query stay small (hundreds of nodes),
    /// where a scan over contiguous keys beats a k-d tree's bookkeeping.
    fn nearest(&self, p: &Pose) -> usize {
        let k = keypoints(p);
        let mut best = (f64::INFINITY, 0);
        for (i, key) in self.keys.iter().enumerate() {
            let d: f64 = key.iter().zip(&k).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Root-to-node path.
    fn path_to(&self, mut i: usize) -> Vec<Pose> {
        let mut out = vec![self.poses[i]];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            out.push(self.poses[i]);
        }
        out.reverse();
        out
    }
}

struct Query<'a> {
    scene: &'a Scene,
    range: f64,
    resolution: f64,
    checks: usize,
}

impl Query<'_> {
    fn valid(&mut self, p: &Pose) -> bool {
        self.checks += 1;
        self.scene.is_valid(p)
    }

    /// Whether the edge a → b is clear at the motion-check resolution (b itself
    /// included, a assumed valid). The far end is checked first, then the midpoints of
    /// ever finer halves (OMPL's order): a blocked edge is mostly found in a few checks,
    /// where a walk from `a` meets the obstacle only when it gets there. The points, and
    /// so the answer, are those of the walk.
    fn edge(&mut self, a: &Pose, b: &Pose) -> bool {
        let steps = (step_length(a, b) / self.resolution).ceil().max(1.0) as usize;
        let at = |i: usize| interpolate(a, b, i as f64 / steps as f64);
        if !self.valid(&at(steps)) {
            return false;
        }
        let mut spans = std::collections::VecDeque::from([(0, steps)]);
        while let Some((lo, hi)) = spans.pop_front() {
            if hi - lo < 2 {
                continue;
            }
            let mid = (lo + hi) / 2;
            if !self.valid(&at(mid)) {
                return false;
            }
            spans.push_back((lo, mid));
            spans.push_back((mid, hi));
        }
        true
    }

    /// The pose at most `range` from `from` towards `to`.
    fn steer(&self, from: &Pose, to: &Pose) -> (Pose, bool) {
        let d = step_length(from, to);
        if d <= self.range {
            (*to, true)
        } else {
            (interpolate(from, to, self.range / d), false)
        }
    }

    /// One extension of `tree` towards `target`: the new node, and whether it is `target`.
    fn extend(&mut self, tree: &mut Tree, target: &Pose) -> Option<(usize, bool)> {
        let near = tree.nearest(target);
        let (new, reached) = self.steer(&tree.poses[near], target);
        let from = tree.poses[near];
        if self.edge(&from, &new) {
            Some((tree.add(new, near), reached))
        } else {
            None
        }
    }
}

/// Plans from `start` to `goal` (world frame) in `scene`.
pub fn plan<R: Rng + ?Sized>(
    start: &Pose,
    goal: &Pose,
    scene: &Scene,
    config: &PlannerConfig,
    rng: &mut R,
) -> Result<PlannedPath, PlanFailure> {
    config.validate()?;
    let extent = scene.extent();
    let mut q = Query {
        scene,
        range: config.range * extent,
        resolution: config.resolution * extent,
        checks: 0,
    };
    if !q.valid(start) {
        return Err(PlanFailure::InvalidStart);
    }
    if !q.valid(goal) {
        return Err(PlanFailure::InvalidGoal);
    }
    let mut iterations = 0;
    let mut path = None;
    // The direct edge first: near goals are often in plain sight.
    if q.edge(start, goal) {
        path = Some(vec![*start, *goal]);
    }
    match config.planner {
        PlannerKind::Rrt if path.is_none() => {
            let mut tree = Tree::new(*start);
            while iterations < config.max_iterations {
                iterations += 1;
                let target = if rng.random::<f64>() < config.goal_bias {
                    *goal
                } else {
                    scene.random_pose(rng)
                };
                if let Some((node, reached)) = q.extend(&mut tree, &target) {
                    let at_goal = reached && target == *goal;
                    // A node within range of the goal tries the goal directly.
                    if at_goal
                        || (step_length(&tree.poses[node], goal) <= q.range
                            && q.edge(&tree.poses[node].clone(), goal))
                    {
                        let mut p = tree.path_to(node);
                        if !at_goal {
                            p.push(*goal);
                        }
                        path = Some(p);
                        break;
                    }
                }
            }
        }
        PlannerKind::RrtConnect if path.is_none() => {
            let (mut a, mut b) = (Tree::new(*start), Tree::new(*goal));
            let mut a_is_start = true;
            while iterations < config.max_iterations {
                iterations += 1;
                let target = scene.random_pose(rng);
                if let Some((node, _)) = q.extend(&mut a, &target) {
                    let new = a.poses[node];
                    // Connect: extend b towards the new node until reached or trapped.
                    loop {
                        match q.extend(&mut b, &new) {
                            Some((bn, true)) => {
                                let mut pa = a.path_to(node);
                                let mut pb = b.path_to(bn);
                                pb.pop(); // the shared node
                                pb.reverse();
                                pa.extend(pb);
                                if !a_is_start {
                                    pa.reverse();
                                }
                                path = Some(pa);
                                break;
                            }
                            Some((_, false)) => continue,
                            None => break,
                        }
                    }
                    if path.is_some() {
                        break;
                    }
                }
                std::mem::swap(&mut a, &mut b);
                a_is_start = !a_is_start;
            }
        }
        _ => {}
    }
    let mut poses = path.ok_or(PlanFailure::Exhausted(config.max_iterations))?;
    shortcut(&mut poses, &mut q, config.shortcut_attempts, rng);
    Ok(PlannedPath {
        poses,
        checks: q.checks,
        iterations,
    })
}

/// Random shortcutting: join two random waypoints directly when the edge is clear. A
/// pair found blocked stays blocked (the waypoints a shortcut keeps are unchanged), so
/// it is not checked again when drawn again.
fn shortcut<R: Rng + ?Sized>(poses: &mut Vec<Pose>, q: &mut Query, attempts: usize, rng: &mut R) {
    let mut blocked: Vec<(Pose, Pose)> = Vec::new();
    for _ in 0..attempts {
        if poses.len() < 3 {
            return;
        }
        let i = rng.random_range(0..poses.len() - 2);
        let j = rng.random_range(i + 2..poses.len());
        let pair = (poses[i], poses[j]);
        if blocked.contains(&pair) {
            continue;
        }
        if q.edge(&pair.0, &pair.1) {
            poses.drain(i + 1..j);
        } else {
            blocked.push(pair);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;
    use rand::SeedableRng;

    #[test]
    fn the_bisected_edge_answers_as_the_walk_with_no_more_checks() {
        let object = nmf_core::Object::builtin("box_a").unwrap();
        let scene = Scene::new(
            object,
            Isometry3::translation(0.5, 0.0, 0.06),
            nmf_core::Gripper::default(),
            &Default::default(),
            [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]],
        )
        .unwrap();
        let mut q = Query {
            scene: &scene,
            range: 0.2,
            resolution: 0.01,
            checks: 0,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut answers = [0usize; 2];
        for _ in 0..5_000 {
            let a = scene.random_pose(&mut rng);
            if !scene.is_valid(&a) {
                continue;
            }
            let b = interpolate(&a, &scene.random_pose(&mut rng), 0.5);
            let steps = (step_length(&a, &b) / q.resolution).ceil().max(1.0) as usize;
            let walk =
                (1..=steps).all(|i| scene.is_valid(&interpolate(&a, &b, i as f64 / steps as f64)));
            q.checks = 0;
            assert_eq!(q.edge(&a, &b), walk);
            assert!(q.checks <= steps);
            answers[usize::from(walk)] += 1;
        }
        // Both answers, often.
        assert!(answers.iter().all(|&n| n > 200), "{answers:?}");
    }
}
