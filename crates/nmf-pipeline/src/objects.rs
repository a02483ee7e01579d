//! Objects as a user gives them: the built-ins, a mesh's description, surface samples,
//! and families of shapes drawn from a seed.

use std::path::PathBuf;

use nmf_core::Object;
use nmf_core::object::family::{Member, ShapeKind};
use nmf_core::object::{BUILTIN_OBJECTS, BuiltinInfo, PlyFormat};
use serde::{Deserialize, Serialize};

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
    /// What the depth camera (`[camera]`, at `camera.eye`) sees of the object standing
    /// in its stable pose `grasps.stable_pose` at `dataset.place`, instead of a sample of
    /// its whole surface (`points` is then ignored: every point the camera returns).
    pub camera: bool,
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
    let sample = if request.camera {
        let rest = nmf_grasp::stable_pose(&o, config.grasps.stable_pose)?;
        let [x, y] = config.dataset.place;
        let pose = nalgebra::Translation3::new(x, y, 0.0) * rest.pose;
        let view = config
            .camera
            .capture(&o, &config.camera.view_of(&o, &pose), seed)?;
        if view.is_empty() {
            invalid!(
                "the camera at {:?} (camera.eye) sees none of {}",
                config.camera.eye,
                o.name()
            );
        }
        view
    } else {
        o.sample_surface(points, seed)?
    };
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

/// A family of objects to write: `train` training and `held_out` held-out shapes drawn
/// from `seed`, the kinds in turn.
#[derive(Clone, Debug)]
pub struct FamilyRequest {
    pub seed: u64,
    pub kinds: Vec<ShapeKind>,
    pub train: usize,
    pub held_out: usize,
    /// Written: OUT/train/NAME.obj, OUT/held-out/NAME.obj and OUT/family.json (last).
    pub out: PathBuf,
}

/// One written member of a family.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FamilyMember {
    #[serde(flatten)]
    pub member: Member,
    /// The mesh, relative to the family's directory.
    pub file: PathBuf,
    /// Extents x, y, z (m) and volume (m³) of the mesh as written.
    pub size: [f64; 3],
    pub volume: f64,
}

/// What `family` wrote: also the content of OUT/family.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Family {
    pub seed: u64,
    pub kinds: Vec<ShapeKind>,
    pub members: Vec<FamilyMember>,
}

/// The file that lists a family's members.
pub const FAMILY_FILE: &str = "family.json";

/// Draws a family and writes each member's mesh (OBJ) and the list: every mesh is read
/// back and must be a clean watertight solid, so a family on disk is one the pipeline
/// accepts. An existing family in `out` is not overwritten.
pub fn family(request: &FamilyRequest) -> Result<Family> {
    let total = request.train + request.held_out;
    if !(1..=100_000).contains(&total) {
        invalid!("--train + --held-out = {total} is out of range 1 ..= 100000");
    }
    if request.kinds.is_empty() {
        invalid!(
            "--kinds is empty; give at least one of {:?}",
            ShapeKind::ALL.map(ShapeKind::name)
        );
    }
    let out = &request.out;
    let list = out.join(FAMILY_FILE);
    if list.exists() {
        invalid!(
            "{}: a family is already there; remove it or choose another --out",
            list.display()
        );
    }
    let _lock = nmf_core::io::lock_dir(out)?;
    for split in ["train", "held-out"] {
        let dir = out.join(split);
        std::fs::create_dir_all(&dir).map_err(|e| crate::error::Error::io(&dir, e))?;
    }
    let mut members = Vec::new();
    for member in nmf_core::object::family::family(
        request.seed,
        &request.kinds,
        request.train,
        request.held_out,
    ) {
        let split = if member.held_out { "held-out" } else { "train" };
        let file = PathBuf::from(split).join(format!("{}.obj", member.name));
        let path = out.join(&file);
        let mesh = member.shape.mesh()?;
        nmf_core::io::write_atomically(&path, |w| nmf_core::object::family::encode_obj(&mesh, w))?;
        let o = Object::load(&path, 1.0)?;
        if !o.is_watertight() || !o.warnings().is_empty() {
            invalid!(
                "{}: the mesh written is not a clean watertight solid: {:?}",
                path.display(),
                o.warnings()
            );
        }
        members.push(FamilyMember {
            member,
            file,
            size: o.extents().into(),
            volume: o.volume(),
        });
    }
    let family = Family {
        seed: request.seed,
        kinds: request.kinds.clone(),
        members,
    };
    let text = serde_json::to_string_pretty(&family)
        .map_err(|e| crate::error::Error::json(&list, e))?
        + "\n";
    nmf_core::io::write_atomically(&list, |w| w.write_all(text.as_bytes()))?;
    Ok(family)
}
