//! Which burn backend trains: the CPU one (flex) always, CUDA and wgpu when built with the
//! `cuda` / `wgpu` features. The training code is the same for all of them.

use std::str::FromStr;

use burn::tensor::Device;

use crate::{Error, Result};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceKind {
    /// burn's flex CPU backend.
    Cpu,
    /// A CUDA GPU by index (feature `cuda`).
    Cuda(usize),
    /// The best wgpu adapter (feature `wgpu`).
    Wgpu,
}

impl FromStr for DeviceKind {
    type Err = Error;

    fn from_str(s: &str) -> Result<DeviceKind> {
        match s {
            "cpu" => Ok(DeviceKind::Cpu),
            "wgpu" => Ok(DeviceKind::Wgpu),
            "cuda" => Ok(DeviceKind::Cuda(0)),
            _ => match s.strip_prefix("cuda:").map(str::parse) {
                Some(Ok(i)) => Ok(DeviceKind::Cuda(i)),
                _ => Err(Error::Config(format!(
                    "device {s:?}: expected cpu, cuda, cuda:N or wgpu"
                ))),
            },
        }
    }
}

impl std::fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceKind::Cpu => write!(f, "cpu"),
            DeviceKind::Cuda(i) => write!(f, "cuda:{i}"),
            DeviceKind::Wgpu => write!(f, "wgpu"),
        }
    }
}

/// Whether `device` (with or without autodiff) is the CPU backend, where the fields'
/// own host code (the heads' training pass, the k-NN and neighbour max) replaces burn's
/// device kernels.
pub(crate) fn on_cpu(device: &Device) -> bool {
    device.clone().inner() == Device::flex()
}

impl DeviceKind {
    /// The burn device (without autodiff); an error when this build lacks the backend.
    pub fn device(self) -> Result<Device> {
        match self {
            DeviceKind::Cpu => Ok(Device::flex()),
            #[cfg(feature = "cuda")]
            DeviceKind::Cuda(i) => Ok(Device::cuda(i)),
            #[cfg(feature = "wgpu")]
            DeviceKind::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DefaultDevice)),
            #[allow(unreachable_patterns)]
            other => Err(Error::Config(format!(
                "device {other}: this build has no such backend (rebuild with `--features {}`)",
                if matches!(other, DeviceKind::Wgpu) {
                    "wgpu"
                } else {
                    "cuda"
                }
            ))),
        }
    }
}
