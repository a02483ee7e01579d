//! Forward kinematics (one configuration, or a batch in structure-of-arrays form) and the
//! geometric Jacobian at the TCP.

// The lane kernels index several arrays by the lane in lock-step; that is the shape the
// vectoriser wants, so clippy's iterator suggestion is declined here.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Matrix6xX, Translation3, UnitQuaternion, Vector3};
use nmf_core::Pose;
use rayon::prelude::*;

use crate::sincos::sin_cos_lanes;
use crate::{JointKind, Robot};

/// Configurations per rayon task in [`Robot::tcp_batch`]: large enough to amortise the
/// task, small enough to balance two to sixteen cores.
const BATCH_CHUNK: usize = 2048;

/// TCP poses of a batch of configurations: `rotation[i]` is row-major, `position[i]` the
/// translation, both in the world frame. Reused between calls without reallocating.
#[derive(Clone, Debug, Default)]
pub struct TcpBatch {
    pub rotation: Vec<[f64; 9]>,
    pub position: Vec<[f64; 3]>,
}

impl TcpBatch {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// The pose of configuration `i`.
    pub fn pose(&self, i: usize) -> Pose {
        let r = Matrix3::from_row_slice(&self.rotation[i]);
        let p = self.position[i];
        Pose::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_matrix(&r),
        )
    }
}

/// A joint origin as a plain rotation matrix and translation, for the batched loop.
#[derive(Clone, Copy)]
struct Frame {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl Frame {
    fn of(p: &Pose) -> Frame {
        Frame {
            r: *p.rotation.to_rotation_matrix().matrix(),
            t: p.translation.vector,
        }
    }
}

impl Robot {
    /// World frames of the movable joints (z-aligned, after their motion) into `out`.
    pub(crate) fn joint_frames_into(&self, q: &[f64], out: &mut Vec<Pose>) {
        out.clear();
        let mut f = self.base;
        for (j, &v) in self.joints.iter().zip(q) {
            f *= moved(&j.origin, j.kind, v);
            out.push(f);
        }
    }

    /// World frames of all links of the chain, in the order of [`Robot::links`].
    pub fn link_frames(&self, q: &[f64]) -> Vec<Pose> {
        let mut frames = Vec::with_capacity(self.dof());
        self.joint_frames_into(q, &mut frames);
        self.links
            .iter()
            .map(|l| match l.joint {
                Some(k) => frames[k] * l.offset,
                None => self.base * l.offset,
            })
            .collect()
    }

    /// World pose of the TCP (the tip link).
    pub fn tcp(&self, q: &[f64]) -> Pose {
        let mut f = self.base;
        for (j, &v) in self.joints.iter().zip(q) {
            f *= moved(&j.origin, j.kind, v);
        }
        f * self.tip_offset()
    }

    fn tip_offset(&self) -> Pose {
        self.links[self.links.len() - 1].offset
    }

    /// Geometric Jacobian at the TCP (6 × dof): rows 0–2 map joint velocities to the TCP's
    /// linear velocity, rows 3–5 to its angular velocity, both in the world frame.
    pub fn jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        self.tcp_and_jacobian(q).1
    }

    /// The TCP pose and the Jacobian from one pass of forward kinematics.
    pub fn tcp_and_jacobian(&self, q: &[f64]) -> (Pose, Matrix6xX<f64>) {
        let mut frames = Vec::with_capacity(self.dof());
        self.joint_frames_into(q, &mut frames);
        let tcp = self.tcp_at(&frames);
        (tcp, self.jacobian_at(&frames, &tcp))
    }

    /// The TCP pose from the joint frames of [`Robot::joint_frames_into`].
    pub(crate) fn tcp_at(&self, frames: &[Pose]) -> Pose {
        frames.last().unwrap_or(&self.base) * self.tip_offset()
    }

    /// The Jacobian at `tcp` from the joint frames of [`Robot::joint_frames_into`].
    pub(crate) fn jacobian_at(&self, frames: &[Pose], tcp: &Pose) -> Matrix6xX<f64> {
        let p = tcp.translation.vector;
        let mut jac = Matrix6xX::zeros(self.dof());
        for (k, (j, f)) in self.joints.iter().zip(frames).enumerate() {
            let z = f.rotation * Vector3::z();
            let (lin, ang) = match j.kind {
                JointKind::Revolute => (z.cross(&(p - f.translation.vector)), z),
                JointKind::Prismatic => (z, Vector3::zeros()),
            };
            jac.fixed_view_mut::<3, 1>(0, k).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, k).copy_from(&ang);
        }
        jac
    }

    /// TCP poses of `n` configurations given joint-major (`q[j * n + i]` is joint `j` of
    /// configuration `i`), computed in parallel chunks without allocating per
    /// configuration. `out` is resized to `n`.
    pub fn tcp_batch(&self, q: &[f64], n: usize, out: &mut TcpBatch) {
        let dof = self.dof();
        assert_eq!(q.len(), dof * n, "tcp_batch: q must hold dof × n values");
        out.rotation.resize(n, [0.0; 9]);
        out.position.resize(n, [0.0; 3]);
        let chain = LaneChain {
            origins: self.joints.iter().map(|j| Frame::of(&j.origin)).collect(),
            kinds: self.joints.iter().map(|j| j.kind).collect(),
            base: Frame::of(&self.base),
            tip: Frame::of(&self.tip_offset()),
        };
        out.rotation
            .par_chunks_mut(BATCH_CHUNK)
            .zip(out.position.par_chunks_mut(BATCH_CHUNK))
            .enumerate()
            .for_each(|(c, (rot, pos))| {
                let start = c * BATCH_CHUNK;
                for (g, (r, p)) in rot.chunks_mut(LANES).zip(pos.chunks_mut(LANES)).enumerate() {
                    chain.tcp_lanes(q, n, start + g * LANES, r, p);
                }
            });
    }
}

/// Configurations evaluated together in [`LaneChain::tcp_lanes`]; the lane loops are
/// written for the compiler to vectorise.
const LANES: usize = 8;

/// The chain in the form the batched kernel reads.
struct LaneChain {
    origins: Vec<Frame>,
    kinds: Vec<JointKind>,
    base: Frame,
    tip: Frame,
}

/// `LANES` frames, structure-of-arrays: `r[3 * row + col][lane]`, `t[row][lane]`.
struct Lanes {
    r: [[f64; LANES]; 9],
    t: [[f64; LANES]; 3],
}

impl Lanes {
    #[inline(always)]
    fn splat(f: &Frame) -> Lanes {
        Lanes {
            r: std::array::from_fn(|e| [f.r[(e / 3, e % 3)]; LANES]),
            t: std::array::from_fn(|i| [f.t[i]; LANES]),
        }
    }

    /// `self ← self · o` for a frame `o` shared by all lanes.
    #[inline(always)]
    fn then(&mut self, o: &Frame) {
        let r = self.r;
        for i in 0..3 {
            for l in 0..LANES {
                self.t[i][l] +=
                    r[3 * i][l] * o.t[0] + r[3 * i + 1][l] * o.t[1] + r[3 * i + 2][l] * o.t[2];
            }
            for j in 0..3 {
                for l in 0..LANES {
                    self.r[3 * i + j][l] = r[3 * i][l] * o.r[(0, j)]
                        + r[3 * i + 1][l] * o.r[(1, j)]
                        + r[3 * i + 2][l] * o.r[(2, j)];
                }
            }
        }
    }
}

impl LaneChain {
    /// TCP poses of configurations `start .. start + rot.len()` (at most `LANES`).
    #[inline]
    fn tcp_lanes(
        &self,
        q: &[f64],
        n: usize,
        start: usize,
        rot: &mut [[f64; 9]],
        pos: &mut [[f64; 3]],
    ) {
        let count = rot.len();
        let mut f = Lanes::splat(&self.base);
        for (k, (o, kind)) in self.origins.iter().zip(&self.kinds).enumerate() {
            f.then(o);
            let row = &q[k * n + start..k * n + start + count];
            let mut v = [0.0; LANES];
            v[..count].copy_from_slice(row);
            match kind {
                JointKind::Revolute => {
                    // f · Rz(v): only the first two columns change.
                    let (s, c) = sin_cos_lanes(&v);
                    for i in 0..3 {
                        for l in 0..LANES {
                            let (c0, c1) = (f.r[3 * i][l], f.r[3 * i + 1][l]);
                            f.r[3 * i][l] = c0 * c[l] + c1 * s[l];
                            f.r[3 * i + 1][l] = c1 * c[l] - c0 * s[l];
                        }
                    }
                }
                JointKind::Prismatic => {
                    for i in 0..3 {
                        for l in 0..LANES {
                            f.t[i][l] += f.r[3 * i + 2][l] * v[l];
                        }
                    }
                }
            }
        }
        f.then(&self.tip);
        for l in 0..count {
            rot[l] = std::array::from_fn(|e| f.r[e][l]);
            pos[l] = [f.t[0][l], f.t[1][l], f.t[2][l]];
        }
    }
}

/// `origin` followed by the joint's motion by `v` about (along) its z axis: the same bits
/// as `origin * Pose::rotation(Vector3::z() * v)` for a revolute joint, for about half the
/// arithmetic. nalgebra builds that rotation as the exponential of (v/2)·k and multiplies
/// through its zero x and y parts (exact additions of zero), which this leaves out; the
/// motion's zero translation leaves `origin`'s as it is.
fn moved(origin: &Pose, kind: JointKind, v: f64) -> Pose {
    match kind {
        JointKind::Revolute => {
            let h = v / 2.0;
            let nn = h * h;
            if nn <= f64::EPSILON * f64::EPSILON {
                return *origin;
            }
            let n = nn.sqrt();
            let (z, w) = (h * (n.sin() / n), n.cos());
            let a = origin.rotation.coords;
            let (ax, ay, az, aw) = (a[0], a[1], a[2], a[3]);
            let r = nalgebra::Quaternion::new(
                aw * w - az * z,
                ax * w + ay * z,
                ay * w - ax * z,
                aw * z + az * w,
            );
            Pose::from_parts(
                origin.translation,
                nalgebra::UnitQuaternion::new_unchecked(r),
            )
        }
        JointKind::Prismatic => origin * Pose::translation(0.0, 0.0, v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The written-out joint motion gives nalgebra's bits, so datasets stay the same.
        #[test]
        fn a_revolute_motion_is_nalgebras_to_the_bit(
            v in prop_oneof![-7.0..7.0f64, -1e-15..1e-15f64, Just(0.0)],
            axis in prop::array::uniform3(-1.0..1.0f64),
            angle in -3.2..3.2f64,
            t in prop::array::uniform3(-1.0..1.0f64),
        ) {
            let origin = Pose::new(Vector3::from(t), Vector3::from(axis) * angle);
            let expected = origin * Pose::rotation(Vector3::z() * v);
            let got = moved(&origin, JointKind::Revolute, v);
            let bits = |p: &Pose| {
                let (r, t) = (p.rotation.coords, p.translation.vector);
                [r[0], r[1], r[2], r[3], t[0], t[1], t[2]].map(f64::to_bits)
            };
            prop_assert_eq!(bits(&got), bits(&expected));
        }
    }
}
