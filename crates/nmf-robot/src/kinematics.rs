//! Forward kinematics (one configuration, or a batch in structure-of-arrays form) and the
//! geometric Jacobian at the TCP.

use nalgebra::{Matrix3, Matrix6xX, Translation3, UnitQuaternion, Vector3};
use nmf_core::Pose;
use rayon::prelude::*;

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

    #[inline(always)]
    fn then(&self, o: &Frame) -> Frame {
        Frame {
            r: self.r * o.r,
            t: self.r * o.t + self.t,
        }
    }
}

impl Robot {
    /// World frames of the movable joints (z-aligned, after their motion) into `out`.
    pub(crate) fn joint_frames_into(&self, q: &[f64], out: &mut Vec<Pose>) {
        out.clear();
        let mut f = self.base;
        for (j, &v) in self.joints.iter().zip(q) {
            f *= j.origin * motion(j.kind, v);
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
            f *= j.origin * motion(j.kind, v);
        }
        f * self.tip_offset()
    }

    fn tip_offset(&self) -> Pose {
        self.links[self.links.len() - 1].offset
    }

    /// Geometric Jacobian at the TCP (6 × dof): rows 0–2 map joint velocities to the TCP's
    /// linear velocity, rows 3–5 to its angular velocity, both in the world frame.
    pub fn jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        let mut frames = Vec::with_capacity(self.dof());
        self.joint_frames_into(q, &mut frames);
        let tcp = frames[frames.len() - 1] * self.tip_offset();
        let p = tcp.translation.vector;
        let mut jac = Matrix6xX::zeros(self.dof());
        for (k, (j, f)) in self.joints.iter().zip(&frames).enumerate() {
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
        let origins: Vec<Frame> = self.joints.iter().map(|j| Frame::of(&j.origin)).collect();
        let kinds: Vec<JointKind> = self.joints.iter().map(|j| j.kind).collect();
        let base = Frame::of(&self.base);
        let tip = Frame::of(&self.tip_offset());
        out.rotation
            .par_chunks_mut(BATCH_CHUNK)
            .zip(out.position.par_chunks_mut(BATCH_CHUNK))
            .enumerate()
            .for_each(|(c, (rot, pos))| {
                let start = c * BATCH_CHUNK;
                for (i, (r_out, p_out)) in rot.iter_mut().zip(pos.iter_mut()).enumerate() {
                    let idx = start + i;
                    let mut f = base;
                    for k in 0..dof {
                        f = f.then(&origins[k]);
                        let v = q[k * n + idx];
                        match kinds[k] {
                            JointKind::Revolute => {
                                // f · Rz(v): only the first two columns change.
                                let (s, co) = v.sin_cos();
                                let c0 = f.r.column(0).into_owned();
                                let c1 = f.r.column(1).into_owned();
                                f.r.set_column(0, &(c0 * co + c1 * s));
                                f.r.set_column(1, &(c1 * co - c0 * s));
                            }
                            JointKind::Prismatic => f.t += f.r.column(2) * v,
                        }
                    }
                    let f = f.then(&tip);
                    *r_out = [
                        f.r[(0, 0)],
                        f.r[(0, 1)],
                        f.r[(0, 2)],
                        f.r[(1, 0)],
                        f.r[(1, 1)],
                        f.r[(1, 2)],
                        f.r[(2, 0)],
                        f.r[(2, 1)],
                        f.r[(2, 2)],
                    ];
                    *p_out = [f.t.x, f.t.y, f.t.z];
                }
            });
    }
}

fn motion(kind: JointKind, v: f64) -> Pose {
    match kind {
        JointKind::Revolute => Pose::rotation(Vector3::z() * v),
        JointKind::Prismatic => Pose::translation(0.0, 0.0, v),
    }
}
