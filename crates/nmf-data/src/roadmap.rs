//! Roadmap labels: the dataset's waypoints joined into one graph, so that a waypoint's
//! label is its shortest path length to a grasp through any of the trajectories, not
//! only along its own.
//!
//! A trajectory's label (paper eq. 1) is the length of the one path its planner found,
//! detours included, so two nearby poses on different trajectories can carry labels that
//! differ by far more than their distance: on box_a, 20 nearest neighbours predict a
//! held-out label no better than 0.41 of the mean predictor's error, and no network fed
//! those labels does much better. Joined by short edges (each waypoint to its nearest
//! waypoints, keypoint metric, at most `radius` long, the straight SE(3) interpolation
//! keeping the open gripper clear of object and table and inside the bounds), the
//! shortest path from each waypoint through the graph to any trajectory's remaining
//! length is a path the free gripper can follow: never longer than the waypoint's own
//! label, and nearly the same for poses near one another.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nmf_core::check::{self, OutOfRange};
use nmf_core::gripper::KEYPOINTS;
use nmf_core::{Pose, step_length};
use nmf_plan::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the roadmap is built.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RoadmapConfig {
    /// Roadmap labels: once all trajectories are made, every waypoint is joined to its
    /// nearest waypoints (keypoint metric) by edges the open gripper can follow straight
    /// (checked against object, table and bounds), and its label becomes its shortest path
    /// length to a grasp through all trajectories; each trajectory's own length stays in
    /// the files as trajectory_length. A planner's detours otherwise give nearby poses very
    /// different labels (see BENCHMARKS.md). 0 neighbours keeps the paper's labels.
    pub neighbours: usize,
    /// Longest edge (keypoint metric, m): about densify.waypoint_spacing.
    pub radius: f64,
    /// Spacing (m) of the collision checks along an edge.
    pub check_spacing: f64,
    /// Every stride-th waypoint of each trajectory (and its last) is joined to its
    /// neighbours; the others pass their labels on along their own trajectory. 1 joins
    /// all; 4 gives labels as consistent at a third of the k-NN, the roadmap's main cost
    /// (see BENCHMARKS.md).
    pub stride: usize,
    /// Of the joined waypoints of each trajectory, every query_stride-th counted back
    /// from its last (the grasp, which always asks) looks for its nearest waypoints; the
    /// others are joined by those that find them. The k-d tree queries are the roadmap's
    /// main cost: 2 leaves a third of them (a near-goal trajectory, a few waypoints long,
    /// then asks from its grasp alone) at nearly the same label consistency; 1 queries
    /// from every joined waypoint (see BENCHMARKS.md).
    pub query_stride: usize,
}

impl Default for RoadmapConfig {
    fn default() -> Self {
        RoadmapConfig {
            neighbours: 8,
            radius: 0.05,
            check_spacing: 0.01,
            stride: 4,
            query_stride: 2,
        }
    }
}

impl RoadmapConfig {
    /// Checks every value's range (a zero check spacing would never finish an edge).
    pub fn validate(&self) -> Result<(), OutOfRange> {
        check::count("roadmap.neighbours", self.neighbours, 0, 1000)?;
        check::real(
            "roadmap.radius",
            self.radius,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        check::real(
            "roadmap.check_spacing",
            self.check_spacing,
            |v| v > 0.0 && v <= 1.0,
            "(0, 1]",
        )?;
        check::count("roadmap.stride", self.stride, 1, 1_000_000)?;
        check::count("roadmap.query_stride", self.query_stride, 1, 1_000_000)
    }

    /// No roadmap: what datasets made before roadmap labels read as.
    pub fn off() -> RoadmapConfig {
        RoadmapConfig {
            neighbours: 0,
            ..RoadmapConfig::default()
        }
    }
}

/// What relabelling did, recorded in the manifest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoadmapStats {
    pub waypoints: u64,
    /// Edges between waypoints of different places along trajectories (both directions
    /// counted once).
    pub edges: u64,
    /// Edges whose interpolation was checked (only those that would shorten a label).
    pub checked: u64,
    /// Checked edges that collide or leave the bounds.
    pub rejected: u64,
    /// Waypoints whose label became shorter by more than 1 mm.
    pub shortened: u64,
    /// Mean label before and after (m).
    pub mean_before: f64,
    pub mean_after: f64,
}

/// The nearest-neighbour coordinates of a pose: three keypoints that fix it (the flange
/// origin and one point on each finger), 9 numbers instead of 18, which keeps the k-d tree
/// fast; the edge weight is then the exact keypoint metric.
fn key(p: &Pose) -> [f32; 9] {
    let mut out = [0.0; 9];
    for (i, k) in [0, 2, 5].into_iter().enumerate() {
        let q = p * nalgebra::Point3::from(KEYPOINTS[k]);
        out[3 * i..3 * i + 3].copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
    }
    out
}

/// Shortest-path labels over the roadmap of `poses` (object frame; rows of one dataset,
/// trajectories contiguous, start first; `continues[i]` says that row `i + 1` is the next
/// waypoint of row `i`'s trajectory), starting from `labels`. Returns the new labels, the
/// goal each now leads to (propagated along the shortest path), and the statistics.
///
/// Memory is what bounds the dataset size here, so every per-waypoint array is flat: the
/// neighbour lists are one array of fixed width, the graph is compressed rows without
/// stored edge lengths (recomputed when an edge is relaxed), and Dijkstra's initial
/// queue is one sorted array beside a heap that holds only the improvements.
pub(crate) fn shortest_labels(
    poses: &[Pose],
    continues: &[bool],
    labels: &[f32],
    goals: &[i32],
    scene: &Scene,
    config: &RoadmapConfig,
) -> (Vec<f32>, Vec<i32>, RoadmapStats) {
    let started = std::time::Instant::now();
    let n = poses.len();
    assert!(
        continues.len() == n && labels.len() == n && goals.len() == n && n < NONE as usize,
        "one entry a waypoint, fewer than 2^32 waypoints"
    );
    let mut stats = RoadmapStats {
        waypoints: n as u64,
        mean_before: mean(labels),
        ..RoadmapStats::default()
    };
    if n == 0 || config.neighbours == 0 {
        stats.mean_after = stats.mean_before;
        return (labels.to_vec(), goals.to_vec(), stats);
    }
    let own_step = |a: usize, b: usize| a.abs_diff(b) == 1 && continues[a.min(b)];
    // The waypoints joined across trajectories: every `stride`-th of each trajectory and
    // its last (the grasp); the others keep only their own steps, along which the labels
    // pass on.
    let stride = config.stride.max(1);
    let query_stride = config.query_stride.max(1);
    let mut nodes: Vec<u32> = Vec::new();
    // Whether each node looks for its neighbours: every `query_stride`-th of its
    // trajectory's nodes counted back from the grasp.
    let mut asks: Vec<bool> = Vec::new();
    let mut position = 0usize;
    for (i, &more) in continues.iter().enumerate() {
        let last = i + 1 == n || !more;
        if position.is_multiple_of(stride) || last {
            nodes.push(i as u32);
        }
        if last {
            let m = nodes.len() - asks.len();
            asks.extend((0..m).map(|k| (m - 1 - k).is_multiple_of(query_stride)));
        }
        position = if last { 0 } else { position + 1 };
    }
    let keys: Vec<[f32; 9]> = nodes.par_iter().map(|&i| key(&poses[i as usize])).collect();
    // Waypoints at one pose are one vertex: the tree holds each pose once, the first
    // waypoint there queries for them all, and the others join it by a zero-length edge.
    // Every trajectory to a goal ends at its very pose, so a goal has thousands of copies;
    // kept apart, they fill each other's neighbour lists and every query near the goal
    // scans them all.
    let bits = |a: u32| keys[a as usize].map(f32::to_bits);
    let mut by_key: Vec<u32> = (0..nodes.len() as u32).collect();
    by_key.par_sort_unstable_by_key(|&a| (bits(a), a));
    let mut first = vec![0u32; nodes.len()];
    let mut unique: Vec<u32> = Vec::new();
    for (r, &a) in by_key.iter().enumerate() {
        if r == 0 || bits(a) != bits(by_key[r - 1]) {
            unique.push(a);
        }
        first[a as usize] = *unique.last().expect("pushed");
    }
    drop(by_key);
    unique.sort_unstable();
    // A vertex looks for neighbours when any of its waypoints asks: the ask passes to the
    // vertex's first waypoint, which stands for it.
    for a in 0..asks.len() {
        if asks[a] {
            asks[first[a] as usize] = true;
        }
    }
    let tree: ImmutableKdTree<f32, 9> = {
        let unique_keys: Vec<[f32; 9]> = unique.iter().map(|&a| keys[a as usize]).collect();
        drop(keys);
        ImmutableKdTree::new_from_slice(&unique_keys).expect("finite keys of a non-empty dataset")
    };
    // The waypoint of each vertex.
    let row = |u: u32| nodes[unique[u as usize] as usize] as usize;
    let k = NonZeroUsize::new((config.neighbours + 1).min(unique.len())).expect("positive");
    // Each vertex's neighbours within the radius (vertex ids, `NONE` past the end), `k`
    // slots a vertex.
    let width = k.get();
    let mut found = vec![NONE; unique.len() * width];
    let query = |u: u32, point: &[f32; 9]| -> Vec<u32> {
        let i = row(u);
        tree.query(point)
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .execute()
            .into_iter()
            .map(|r| r.item)
            .filter(|&v| v != u && step_length(&poses[i], &poses[row(v)]) <= config.radius)
            .collect()
    };
    // Queried in the tree's leaf order, a block at a time, so that consecutive queries
    // visit the same leaves while they are in cache; each answer is the same in any order.
    let mut leaves = tree.iter();
    loop {
        let block: Vec<(u32, [f32; 9])> = leaves
            .by_ref()
            .filter(|(u, _)| asks[unique[*u as usize] as usize])
            .take(1 << 14)
            .collect();
        if block.is_empty() {
            break;
        }
        let lists: Vec<Vec<u32>> = block.par_iter().map(|(u, p)| query(*u, p)).collect();
        for ((u, _), list) in block.iter().zip(lists) {
            let at = *u as usize * width;
            found[at..at + list.len()].copy_from_slice(&list);
        }
    }
    drop((tree, asks));
    log::debug!(
        "roadmap: k-d tree over {} poses and their neighbours in {:.1?}",
        unique.len(),
        started.elapsed()
    );
    let neighbours = |u: u32| {
        let at = u as usize * width;
        found[at..at + width]
            .iter()
            .copied()
            .take_while(|&v| v != NONE)
    };
    // Every edge once or more: the neighbour pairs (a pair both found is visited from its
    // lower vertex; a trajectory's own step is added below), each copy to its first, and
    // the trajectories' own steps (already checked when they were made).
    let each_edge = |visit: &mut dyn FnMut(usize, usize)| {
        for u in 0..unique.len() as u32 {
            let i = row(u);
            for v in neighbours(u) {
                let j = row(v);
                if !(own_step(i, j) || (v < u && neighbours(v).any(|w| w == u))) {
                    visit(i, j);
                }
            }
        }
        for (a, &f) in first.iter().enumerate() {
            if f as usize != a {
                visit(nodes[a] as usize, nodes[f as usize] as usize);
            }
        }
        for (i, &more) in continues[..n - 1].iter().enumerate() {
            if more {
                visit(i, i + 1);
            }
        }
    };
    let graph = Graph::symmetric(n, each_edge);
    drop((found, first, unique, nodes));
    stats.edges = (0..n)
        .into_par_iter()
        .map(|i| {
            graph
                .neighbours(i)
                .iter()
                .filter(|&&j| j as usize > i && !own_step(i, j as usize))
                .count() as u64
        })
        .sum();
    log::debug!(
        "roadmap: {n} waypoints, {} edges in {:.1?}",
        stats.edges,
        started.elapsed()
    );
    // Edge lengths in f32, the labels' precision: each directed edge's once, in parallel,
    // in the graph's order, for both searches.
    let lengths = graph.per_edge(|u, v| step_length(&poses[u], &poses[v]) as f32);
    let clear =
        |u: usize, v: usize| scene.straight_is_clear(&poses[u], &poses[v], config.check_spacing);
    // The shortest paths over the clear edges: the search checks an edge when it would
    // shorten a label, the one time it asks about it (from the first of its two ends to
    // settle; at the other the first is done). Each waypoint leads to the goal of the
    // root of its tree (a parent settles first).
    let mut goal = goals.to_vec();
    let usable = |u: u32, v: u32| {
        if own_step(u as usize, v as usize) {
            return true;
        }
        stats.checked += 1;
        let ok = clear(u as usize, v as usize);
        stats.rejected += u64::from(!ok);
        ok
    };
    let (dist, _) = dijkstra(&graph, &lengths, labels, usable, |v, p| {
        goal[v] = goal[p as usize];
    });
    log::debug!(
        "roadmap: {} edges checked, {} blocked, at {:.1?}",
        stats.checked,
        stats.rejected,
        started.elapsed()
    );
    let out: Vec<f32> = dist
        .iter()
        .zip(labels)
        .map(|(&d, &l)| (d as f32).min(l))
        .collect();
    stats.shortened = out
        .iter()
        .zip(labels)
        .filter(|(a, b)| **b - **a > 1e-3)
        .count() as u64;
    stats.mean_after = mean(&out);
    (out, goal, stats)
}

const NONE: u32 = u32::MAX;

/// An undirected graph over the waypoints as compressed rows: each waypoint's neighbours,
/// ascending, at `targets[offsets[i]..offsets[i + 1]]`.
struct Graph {
    offsets: Vec<usize>,
    targets: Vec<u32>,
}

impl Graph {
    /// The graph of the edges `each_edge` visits (both directions of each; an edge
    /// visited twice is one). `each_edge` runs twice, to count and to fill.
    fn symmetric(n: usize, each_edge: impl Fn(&mut dyn FnMut(usize, usize))) -> Graph {
        let mut offsets = vec![0usize; n + 1];
        each_edge(&mut |i, j| {
            offsets[i] += 1;
            offsets[j] += 1;
        });
        // Starts, then each start advanced past its fill, then shifted back to starts.
        let mut total = 0;
        for o in offsets.iter_mut() {
            let count = *o;
            *o = total;
            total += count;
        }
        let mut targets = vec![0u32; total];
        each_edge(&mut |i, j| {
            targets[offsets[i]] = j as u32;
            offsets[i] += 1;
            targets[offsets[j]] = i as u32;
            offsets[j] += 1;
        });
        offsets.copy_within(0..n, 1);
        offsets[0] = 0;
        // Each row sorted (in parallel, blocks of rows), then deduplicated and packed.
        const BLOCK: usize = 4096;
        let mut rest = &mut targets[..];
        let mut blocks = Vec::new();
        for b in (0..n).step_by(BLOCK) {
            let end = (b + BLOCK).min(n);
            let (head, tail) = rest.split_at_mut(offsets[end] - offsets[b]);
            blocks.push((b, end, head));
            rest = tail;
        }
        blocks.into_par_iter().for_each(|(b, end, block)| {
            let base = offsets[b];
            for i in b..end {
                block[offsets[i] - base..offsets[i + 1] - base].sort_unstable();
            }
        });
        let mut w = 0;
        for i in 0..n {
            let (from, to) = (offsets[i], offsets[i + 1]);
            offsets[i] = w;
            for r in from..to {
                if r == from || targets[r] != targets[r - 1] {
                    targets[w] = targets[r];
                    w += 1;
                }
            }
        }
        offsets[n] = w;
        targets.truncate(w);
        targets.shrink_to_fit();
        Graph { offsets, targets }
    }

    /// Waypoint `i`'s edges as indices into `targets` (and into any per-edge array).
    fn edges(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    fn neighbours(&self, i: usize) -> &[u32] {
        &self.targets[self.edges(i)]
    }

    /// `f(u, v)` for each directed edge, in parallel, in the graph's order.
    fn per_edge(&self, f: impl Fn(usize, usize) -> f32 + Sync) -> Vec<f32> {
        let f = &f;
        (0..self.offsets.len() - 1)
            .into_par_iter()
            .flat_map_iter(|u| self.neighbours(u).iter().map(move |&v| f(u, v as usize)))
            .collect()
    }
}

/// Dijkstra from every waypoint at once, each starting at its own label, over the edges
/// `usable` allows, of lengths `lengths` (one a directed edge, in the graph's order); ties
/// broken by index, so the result does not depend on the thread count. `settled(v, p)` is
/// called as each waypoint `v` settles with a parent `p` on its shortest path (so `p`
/// settled before). Returns the distances and each waypoint's parent (`NONE` for those
/// that kept their own label).
fn dijkstra(
    graph: &Graph,
    lengths: &[f32],
    labels: &[f32],
    mut usable: impl FnMut(u32, u32) -> bool,
    mut settled: impl FnMut(usize, u32),
) -> (Vec<f64>, Vec<u32>) {
    let n = labels.len();
    let mut dist: Vec<f64> = labels.iter().map(|&l| l as f64).collect();
    let mut parent = vec![NONE; n];
    let mut done = vec![false; n];
    // Every waypoint enters at its own label: those entries are one sorted array, and
    // the heap holds only the shorter distances found since; popping the smaller head of
    // the two is popping one heap that held both.
    let start = |i: u32| ((labels[i as usize] as f64).to_bits(), i);
    let mut queue: Vec<u32> = (0..n as u32).collect();
    queue.par_sort_unstable_by_key(|&i| start(i));
    let mut next = 0;
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    loop {
        let from_queue = queue.get(next).map(|&i| start(i));
        let (bits, u) = match (from_queue, heap.peek()) {
            (Some(q), Some(&Reverse(h))) if h < q => {
                heap.pop();
                h
            }
            (Some(q), _) => {
                next += 1;
                q
            }
            (None, Some(&Reverse(h))) => {
                heap.pop();
                h
            }
            (None, None) => break,
        };
        let u = u as usize;
        if done[u] || bits != dist[u].to_bits() {
            continue;
        }
        done[u] = true;
        if parent[u] != NONE {
            settled(u, parent[u]);
        }
        for (&v, &length) in graph.neighbours(u).iter().zip(&lengths[graph.edges(u)]) {
            let v = v as usize;
            if done[v] {
                continue;
            }
            let candidate = dist[u] + length as f64;
            // Gains below a micrometre are rounding (a trajectory's own steps recomputed
            // from the stored f32 poses), not a shorter way.
            if candidate >= dist[v] - 1e-6 || !usable(u as u32, v as u32) {
                continue;
            }
            dist[v] = candidate;
            parent[v] = u as u32;
            heap.push(Reverse((candidate.to_bits(), v as u32)));
        }
    }
    (dist, parent)
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    use nmf_core::{Gripper, Object, remaining_path_lengths};

    /// A thin wall (the object: 0.3 × 0.01 × 0.3 m, normal along y) floating above the
    /// table, and trajectories of a downward-pointing gripper on either side of it.
    fn scene() -> Scene {
        let wall = Object::cuboid("wall", [0.3, 0.01, 0.3]).unwrap();
        Scene::new(
            wall,
            Isometry3::translation(0.5, 0.0, 0.2),
            Gripper::default(),
            &nmf_core::distance::GridSpec::default(),
            [[0.2, -0.35, 0.0], [0.8, 0.35, 0.6]],
        )
        .unwrap()
    }

    /// Whether each row's next row is its trajectory's next waypoint.
    fn continues(ids: &[i64]) -> Vec<bool> {
        (0..ids.len())
            .map(|i| i + 1 < ids.len() && ids[i + 1] == ids[i])
            .collect()
    }

    /// The gripper pointing down with its TCP at `tcp` (object frame).
    fn down(tcp: [f64; 3]) -> Pose {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        Isometry3::from_parts(Vector3::from(tcp).into(), rot) * Gripper::tcp().inverse()
    }

    /// Straight segments through `corners`, cut every 0.02 m.
    fn path(corners: &[[f64; 3]]) -> Vec<Pose> {
        let mut out = vec![down(corners[0])];
        for pair in corners.windows(2) {
            let (a, b) = (Vector3::from(pair[0]), Vector3::from(pair[1]));
            let n = ((b - a).norm() / 0.02).ceil() as usize;
            out.extend((1..=n).map(|i| {
                let p = a + (b - a) * (i as f64 / n as f64);
                down([p.x, p.y, p.z])
            }));
        }
        out
    }

    #[test]
    fn labels_shorten_through_free_space_and_not_through_the_object() {
        let scene = scene();
        let (side, over) = (0.045, 0.25);
        let trajectories = [
            // 0: straight to the goal at x = -0.1 on the + side.
            path(&[[0.1, side, 0.0], [-0.1, side, 0.0]]),
            // 1: from just across the wall from that goal, the long way: along the
            // - side, over the wall, back along the + side.
            path(&[
                [-0.1, -side, 0.0],
                [0.1, -side, 0.0],
                [0.1, -side, over],
                [0.1, side, over],
                [0.1, side, 0.0],
                [-0.1, side, 0.0],
            ]),
            // 2: from 4 cm beside trajectory 0's start, up and over to the goal.
            path(&[
                [0.1, side + 0.04, 0.0],
                [0.1, side + 0.04, over],
                [-0.1, side, over],
                [-0.1, side, 0.0],
            ]),
        ];
        let (mut poses, mut ids, mut labels, mut goals) = (vec![], vec![], vec![], vec![]);
        for (t, p) in trajectories.iter().enumerate() {
            assert!(p.iter().all(|q| scene.is_valid(&(scene.object_pose() * q))));
            labels.extend(remaining_path_lengths(p).iter().map(|&l| l as f32));
            poses.extend_from_slice(p);
            ids.extend(std::iter::repeat_n(t as i64, p.len()));
            goals.extend(std::iter::repeat_n(t as i32, p.len()));
        }
        let config = RoadmapConfig {
            neighbours: 8,
            radius: 0.1,
            check_spacing: 0.01,
            stride: 1,
            query_stride: 1,
        };
        let (out, goal, stats) =
            shortest_labels(&poses, &continues(&ids), &labels, &goals, &scene, &config);
        let start = |t: usize| trajectories[..t].iter().map(Vec::len).sum::<usize>();
        // Never longer; trajectory 0 is already straight.
        assert!(out.iter().zip(&labels).all(|(a, b)| a <= b));
        assert_eq!(
            out[..trajectories[0].len()],
            labels[..trajectories[0].len()]
        );
        // Trajectory 2's start: 4 cm to trajectory 0's start, then 0.2 m, not its own
        // 0.74 m detour; and it now leads to trajectory 0's goal.
        let s2 = start(2);
        assert!(labels[s2] > 0.7, "{}", labels[s2]);
        assert!((0.2..=0.241).contains(&out[s2]), "{}", out[s2]);
        assert_eq!(goal[s2], 0);
        // Trajectory 1's start is 9 cm from the goal, across the wall: the edge through it
        // is refused, so its label stays about its own length.
        let s1 = start(1);
        assert!(out[s1] > 0.8, "{} (own {})", out[s1], labels[s1]);
        assert!(stats.rejected > 0 && stats.checked >= stats.rejected);
        assert!(stats.shortened > 0 && stats.mean_after < stats.mean_before);
        assert_eq!(stats.waypoints, poses.len() as u64);
        // Joining every 3rd waypoint only, or every 2nd asking for neighbours (the others
        // joined only by those that find them): the same shortcut, over fewer edges (the
        // goal index may then be either of the two at the goal's pose).
        let sparse = [
            RoadmapConfig {
                stride: 3,
                ..config.clone()
            },
            RoadmapConfig {
                query_stride: 2,
                ..config
            },
        ];
        for sparse in &sparse {
            let (fewer, _, few) =
                shortest_labels(&poses, &continues(&ids), &labels, &goals, &scene, sparse);
            assert!((0.2..=0.241).contains(&fewer[s2]), "{}", fewer[s2]);
            assert!(fewer[s1] > 0.8);
            assert!(fewer.iter().zip(&labels).all(|(a, b)| a <= b));
            assert!(few.edges < stats.edges && few.edges > 0);
        }
        // Off: the labels as they were.
        let (same, _, _) = shortest_labels(
            &poses,
            &continues(&ids),
            &labels,
            &goals,
            &scene,
            &RoadmapConfig::off(),
        );
        assert_eq!(same, labels);
    }

    #[test]
    fn waypoints_at_one_pose_are_one_vertex() {
        // Thirty one-waypoint trajectories at one pose, each with its own label, the
        // shortest last: every copy takes the shortest, though each waypoint has far fewer
        // neighbours than the pose has copies.
        let scene = scene();
        let p = down([0.1, 0.1, 0.1]);
        assert!(scene.is_valid(&(scene.object_pose() * p)));
        let n = 30;
        let poses = vec![p; n];
        let ids: Vec<i64> = (0..n as i64).collect();
        let labels: Vec<f32> = (0..n)
            .map(|i| if i + 1 == n { 0.3 } else { 1.0 + i as f32 })
            .collect();
        let goals: Vec<i32> = (0..n as i32).collect();
        let config = RoadmapConfig {
            neighbours: 3,
            ..RoadmapConfig::default()
        };
        let (out, goal, stats) =
            shortest_labels(&poses, &continues(&ids), &labels, &goals, &scene, &config);
        assert!(out.iter().all(|&l| (l - 0.3).abs() < 1e-6), "{out:?}");
        assert!(goal.iter().all(|&g| g == n as i32 - 1), "{goal:?}");
        assert_eq!(stats.edges, n as u64 - 1);
    }

    proptest::proptest! {
        /// The compressed graph holds exactly the visited edges, both ways, once, in
        /// order; the search over it gives every waypoint the shortest of its own label
        /// and a neighbour's distance plus the edge (Bellman-Ford as the reference), with
        /// parents on those paths.
        #[test]
        fn the_graph_and_the_search_match_plain_references(
            n in 2usize..40,
            pairs in proptest::collection::vec((0usize..40, 0usize..40, 1u32..200), 0..150),
            labels in proptest::collection::vec(0u32..1000, 40),
        ) {
            let edges: Vec<(usize, usize, f32)> = pairs
                .iter()
                .map(|&(a, b, w)| (a % n, b % n, w as f32 * 1e-3))
                .filter(|&(a, b, _)| a != b)
                .collect();
            let graph = Graph::symmetric(n, |visit| {
                for &(a, b, _) in &edges {
                    visit(a, b);
                }
            });
            let mut expected = vec![std::collections::BTreeSet::new(); n];
            for &(a, b, _) in &edges {
                expected[a].insert(b as u32);
                expected[b].insert(a as u32);
            }
            for (i, e) in expected.iter().enumerate() {
                proptest::prop_assert_eq!(graph.neighbours(i), &e.iter().copied().collect::<Vec<_>>()[..]);
            }
            // One length per pair (the first drawn), the same both ways.
            let mut lengths = std::collections::HashMap::new();
            for &(a, b, w) in &edges {
                lengths.entry((a.min(b), a.max(b))).or_insert(w);
            }
            let length = |u: usize, v: usize| lengths[&(u.min(v), u.max(v))];
            let labels: Vec<f32> = labels[..n].iter().map(|&l| l as f32 * 1e-3).collect();
            let mut order = Vec::new();
            let (dist, parent) = dijkstra(&graph, &graph.per_edge(length), &labels, |_, _| true, |v, p| {
                order.push((v, p));
            });
            let mut reference: Vec<f64> = labels.iter().map(|&l| l as f64).collect();
            for _ in 0..n {
                for (&(a, b), &w) in &lengths {
                    for (u, v) in [(a, b), (b, a)] {
                        reference[v] = reference[v].min(reference[u] + w as f64);
                    }
                }
            }
            for v in 0..n {
                // Gains under a micrometre a step are not taken.
                proptest::prop_assert!((dist[v] - reference[v]).abs() <= 1e-6 * n as f64, "{v}: {} vs {}", dist[v], reference[v]);
                if parent[v] != NONE {
                    let p = parent[v] as usize;
                    proptest::prop_assert!((dist[v] - dist[p] - length(p, v) as f64).abs() < 1e-9);
                    proptest::prop_assert!(order.iter().position(|&(x, _)| x == p).is_none_or(|i| order.iter().position(|&(x, _)| x == v).is_some_and(|j| i < j)));
                } else {
                    proptest::prop_assert_eq!(dist[v], labels[v] as f64);
                }
            }
            proptest::prop_assert_eq!(order.len(), parent.iter().filter(|&&p| p != NONE).count());
        }
    }
}
