//! Objects as a user gives them: the built-ins, a mesh's description, and surface samples.

use std::path::PathBuf;

use nmf_core::Object;
use nmf_core::object::{BUILTIN_OBJECTS, BuiltinInfo, PlyFormat};
use serde::Serialize;

use crate::ObjectRef;
use crate::config::Config;
use crate::error::{Context, Result, invalid};

/// A built-in object.
#[derive(Clone, Debug, Serialize)]
pub struct Builtin {
    pub name: &'static str,
    /// Extents x, y, z (m).
    pub size: [f64; 3],
    pub volume: f64,
    pub description: &'static str,
}

/// The built-in objects with their sizes.
pub fn builtins() -> Result<Vec<Builtin>> {
    BuiltinInfo::all()
        .iter()
        .map(|info| {
            let o = Object::builtin(info.name)?;
            Ok(Builtin {
                name: info.name,
                size: o.extents().into(),
                volume: o.volume(),
                description: info.description,
            })
        })
        .collect()
}

/// An object's mesh, checked and measured.
#[derive(Clone, Debug, Serialize)]
pub struct Description {
    pub name: String,
    pub builtin: bool,
    pub vertices: usize,
    pub triangles: usize,
    pub size: [f64; 3],
    /// Bounding box corners, min then max (m).
    pub bounds: [[f64; 3]; 2],
    pub area: f64,
    pub volume: f64,
    pub watertight: bool,
    pub warnings: Vec<String>,
}

/// Loads an object and describes it.
pub fn describe(object: &ObjectRef) -> Result<Description> {
    let o = object.load()?;
    let (lo, hi) = o.bounds();
    Ok(Description {
        name: o.name().to_string(),
        builtin: BUILTIN_OBJECTS.contains(&object.name.as_str()),
        vertices: o.vertices().len(),
        triangles: o.triangles().len(),
        size: o.extents().into(),
        bounds: [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]],
        area: o.area(),
        volume: o.volume(),
        watertight: o.is_watertight(),
        warnings: o.warnings().to_vec(),
    })
}

/// An area-weighted surface sample to write; `None` takes the configuration's value.
#[derive(Clone, Debug)]
pub struct SampleRequest {
    pub object: ObjectRef,
    /// Points (`object.cloud_points`).
    pub points: Option<usize>,
    /// Random seed (`seed`).
    pub seed: Option<u64>,
    /// The PLY file written: points and normals in the object frame.
    pub out: PathBuf,
    /// ASCII PLY instead of binary little-endian.
    pub ascii: bool,
}

/// What was written.
#[derive(Clone, Debug, Serialize)]
pub struct SampleResult {
    pub object: String,
    pub points: usize,
    pub seed: u64,
    pub format: &'static str,
    pub out: PathBuf,
}

/// Samples the object's surface (area-weighted, with normals) and writes it as PLY.
pub fn sample(config: &Config, request: &SampleRequest) -> Result<SampleResult> {
    config.validate()?;
    let points = request.points.unwrap_or(config.object.cloud_points);
    let seed = request.seed.unwrap_or(config.seed);
    if !(1..=Object::MAX_SAMPLES).contains(&points) {
        invalid!(
            "--points = {points} is out of range 1 ..= {}",
            Object::MAX_SAMPLES
        );
    }
    let o = request.object.load()?;
    let sample = o.sample_surface(points, seed)?;
    let (format, name) = if request.ascii {
        (PlyFormat::Ascii, "ascii")
    } else {
        (PlyFormat::BinaryLittleEndian, "binary_little_endian")
    };
    sample
        .write_ply(&request.out, format)
        .with_context(|| format!("cannot write the sample of {}", o.name()))?;
    Ok(SampleResult {
        object: o.name().to_string(),
        points: sample.len(),
        seed,
        format: name,
        out: request.out.clone(),
    })
}
