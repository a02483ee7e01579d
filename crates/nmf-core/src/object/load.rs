//! Reading OBJ (tobj), STL (stl_io, ASCII or binary) and COLLADA (mesh-loader: every
//! geometry of the file, scaled by its `<unit meter>` and placed by its scene's node
//! transforms, whose translations mesh-loader takes unscaled; `up_axis` is not applied)
//! into raw triangles. Validation
//! happens afterwards, the same for every source, in `Object::from_triangles`.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use nalgebra::Point3;

use super::RawMesh;
use crate::{Error, Result};

/// The mesh formats [`Object::load`](crate::Object::load) reads, by file extension (any case).
pub const MESH_EXTENSIONS: [&str; 3] = ["obj", "stl", "dae"];

/// Whether `path` names a file of a format [`Object::load`](crate::Object::load) reads (by its
/// extension).
pub fn is_mesh_file(path: &Path) -> bool {
    path.is_file()
        && path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

pub(super) fn read_mesh(path: &Path) -> Result<RawMesh> {
    let name = path.display().to_string();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let file = File::open(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        error: source,
    })?;
    let mut reader = BufReader::new(file);
    match ext.as_deref() {
        Some("obj") => read_obj(&name, &mut reader),
        Some("stl") => read_stl(&name, &mut reader),
        Some("dae") => read_dae(&name, &mut reader),
        _ => Err(Error::mesh(
            name,
            "unknown mesh format (expected a .obj, .stl or .dae file, or a built-in object name)",
        )),
    }
}

fn read_obj(name: &str, reader: &mut BufReader<File>) -> Result<RawMesh> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    // Materials do not matter for geometry; a missing .mtl must not fail the load.
    let (models, _materials) =
        tobj::load_obj_buf(reader, &options, |_| Err(tobj::LoadError::OpenFileFailed)).map_err(
            |e| Error::Malformed {
                source_name: name.to_string(),
                format: "OBJ",
                source: Box::new(e),
            },
        )?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for m in &models {
        let base = vertices.len() as u32;
        let mesh = &m.mesh;
        vertices.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)),
        );
        triangles.extend(
            mesh.indices
                .chunks_exact(3)
                .map(|t| [base + t[0], base + t[1], base + t[2]]),
        );
    }
    if triangles.is_empty() {
        return Err(Error::mesh(name, "the OBJ file has no faces"));
    }
    Ok((vertices, triangles))
}

fn read_stl(name: &str, reader: &mut BufReader<File>) -> Result<RawMesh> {
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| Error::mesh(name, e.to_string()))?;
    // A binary STL is 84 bytes of header and count, then 50 per triangle. Many CAD
    // exporters start its free-form header with "solid", which makes stl_io take it for
    // ASCII; the size settles it, and the header carries nothing nmf reads.
    if bytes.len() >= 84 {
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        if bytes.len() as u64 == 84 + 50 * count {
            bytes[..80].fill(0);
        }
    }
    let mesh = stl_io::read_stl(&mut std::io::Cursor::new(bytes)).map_err(|e| {
        // "failed to fill whole buffer" says less than this.
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            Error::mesh(name, "malformed STL: the file is empty or truncated")
        } else {
            Error::Malformed {
                source_name: name.to_string(),
                format: "STL",
                source: Box::new(e),
            }
        }
    })?;
    if mesh.faces.is_empty() {
        return Err(Error::mesh(name, "the STL file has no triangles"));
    }
    let vertices = mesh
        .vertices
        .iter()
        .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let triangles = mesh
        .faces
        .iter()
        .map(|f| f.vertices.map(|i| i as u32))
        .collect();
    Ok((vertices, triangles))
}

fn read_dae(name: &str, reader: &mut BufReader<File>) -> Result<RawMesh> {
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| Error::mesh(name, e.to_string()))?;
    let scene = mesh_loader::Loader::default()
        .load_collada_from_slice(&bytes, name)
        .map_err(|e| Error::Malformed {
            source_name: name.to_string(),
            format: "COLLADA",
            source: Box::new(e),
        })?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for mesh in &scene.meshes {
        let Ok(base) = u32::try_from(vertices.len()) else {
            return Err(Error::mesh(name, "too many vertices"));
        };
        vertices.extend(
            mesh.vertices
                .iter()
                .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64)),
        );
        triangles.extend(mesh.faces.iter().map(|f| f.map(|i| base + i)));
    }
    if triangles.is_empty() {
        return Err(Error::mesh(name, "the COLLADA file has no triangles"));
    }
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::super::Object;
    use std::io::Write;

    fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let p = dir.path().join(name);
        std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
        p
    }

    const CUBE_OBJ: &str = "\
mtllib missing.mtl
v -0.02 -0.02 -0.02\nv 0.02 -0.02 -0.02\nv -0.02 0.02 -0.02\nv 0.02 0.02 -0.02
v -0.02 -0.02 0.02\nv 0.02 -0.02 0.02\nv -0.02 0.02 0.02\nv 0.02 0.02 0.02
f 1 5 7 3\nf 2 4 8 6\nf 1 2 6 5\nf 3 7 8 4\nf 1 3 4 2\nf 5 6 8 7
";

    #[test]
    fn obj_quads_load_as_a_watertight_cube() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(&dir, "cube.obj", CUBE_OBJ.as_bytes());
        let o = Object::load(&p, 1.0).unwrap();
        assert_eq!(o.triangles().len(), 12);
        assert!(o.is_watertight(), "{:?}", o.warnings());
        assert!((o.volume() - 0.04f64.powi(3)).abs() < 1e-9);
        // Millimetres with a scale.
        let mm = CUBE_OBJ.replace("0.02", "20");
        let p = write(&dir, "mm.obj", mm.as_bytes());
        assert!(
            Object::load(&p, 1.0)
                .unwrap_err()
                .to_string()
                .contains("in metres")
        );
        assert!((Object::load(&p, 0.001).unwrap().extents().x - 0.04).abs() < 1e-6);
    }

    /// A cube of 10 units (UNIT m each), moved UP units up by its scene node.
    const CUBE_DAE: &str = r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit meter="UNIT"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="cube-mesh" name="cube"><mesh>
    <source id="cube-positions">
      <float_array id="cube-positions-array" count="24">0 0 0 10 0 0 10 10 0 0 10 0 0 0 10 10 0 10 10 10 10 0 10 10</float_array>
      <technique_common><accessor source="#cube-positions-array" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common>
    </source>
    <vertices id="cube-vertices"><input semantic="POSITION" source="#cube-positions"/></vertices>
    <triangles count="12"><input semantic="VERTEX" source="#cube-vertices" offset="0"/>
      <p>0 2 1 0 3 2 4 5 6 4 6 7 0 1 5 0 5 4 2 3 7 2 7 6 0 4 7 0 7 3 1 2 6 1 6 5</p>
    </triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="Scene" name="Scene">
    <node id="cube" name="cube"><translate>0 0 UP</translate><instance_geometry url="#cube-mesh"/></node>
  </visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#Scene"/></scene>
</COLLADA>
"##;

    #[test]
    fn collada_loads_in_metres_where_its_scene_places_it() {
        let dir = tempfile::tempdir().unwrap();
        let cube = |unit: &str, up: &str, scale: f64| {
            let text = CUBE_DAE.replace("UNIT", unit).replace("UP", up);
            Object::load(&write(&dir, "cube.dae", text.as_bytes()), scale).unwrap()
        };
        // Centimetres: a 10 cm cube.
        let o = cube("0.01", "0", 1.0);
        assert_eq!(o.triangles().len(), 12);
        assert!(o.is_watertight(), "{:?}", o.warnings());
        assert!((o.volume() - 0.1f64.powi(3)).abs() < 1e-6, "{}", o.volume());
        // Metres, its node 1 m up, then scaled by 0.01: the node's move is applied.
        let (lo, hi) = cube("1", "1", 0.01).bounds();
        assert!(
            (lo.z - 0.01).abs() < 1e-6 && (hi.z - 0.11).abs() < 1e-6,
            "{lo} {hi}"
        );
        let broken = write(&dir, "broken.dae", b"<COLLADA><library_geometries>");
        let e = Object::load(&broken, 1.0).unwrap_err().to_string();
        assert!(e.contains("broken.dae") && e.contains("COLLADA"), "{e}");
    }

    #[test]
    fn stl_ascii_and_binary_load() {
        let dir = tempfile::tempdir().unwrap();
        let cube = Object::builtin("box_d").unwrap();
        let tris: Vec<stl_io::Triangle> = cube
            .triangles()
            .iter()
            .map(|t| {
                let v = t.map(|i| {
                    let p = cube.vertices()[i as usize];
                    stl_io::Vector::new([p.x as f32, p.y as f32, p.z as f32])
                });
                stl_io::Triangle {
                    normal: stl_io::Vector::new([0.0, 0.0, 0.0]),
                    vertices: v,
                }
            })
            .collect();
        let mut bin = Vec::new();
        stl_io::write_stl(&mut bin, tris.iter()).unwrap();
        let p = write(&dir, "cube.STL", &bin);
        let o = Object::load(&p, 1.0).unwrap();
        assert!(
            o.is_watertight() && o.warnings().is_empty(),
            "{:?}",
            o.warnings()
        );
        assert!((o.volume() - cube.volume()).abs() < 1e-8);
        // A binary file whose header starts with "solid " (as many CAD exporters write).
        bin[..22].copy_from_slice(b"solid part exported by");
        let p = write(&dir, "cad.stl", &bin);
        assert!((Object::load(&p, 1.0).unwrap().volume() - cube.volume()).abs() < 1e-8);

        let mut ascii = String::from("solid cube\n");
        for t in &tris {
            ascii += "facet normal 0 0 0\nouter loop\n";
            for v in &t.vertices {
                ascii += &format!("vertex {} {} {}\n", v[0], v[1], v[2]);
            }
            ascii += "endloop\nendfacet\n";
        }
        ascii += "endsolid cube\n";
        let p = write(&dir, "cube_ascii.stl", ascii.as_bytes());
        assert!(Object::load(&p, 1.0).unwrap().is_watertight());
    }

    #[test]
    fn bad_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let err = |name: &str, bytes: &[u8]| {
            let p = write(&dir, name, bytes);
            let e = Object::load(&p, 1.0).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
            e
        };
        assert!(err("empty.stl", b"").contains("empty"));
        assert!(err("bad.obj", b"v 0 0 zero\nf 1 2 3\n").contains("malformed OBJ"));
        assert!(err("nofaces.obj", b"v 0 0 0\nv 1 0 0\n").contains("no faces"));
        assert!(err("range.obj", b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 7\n").contains("OBJ"));
        assert!(err("mesh.ply", b"ply\n").contains("unknown mesh format"));
        let missing = dir.path().join("missing.obj");
        let e = Object::load(&missing, 1.0).unwrap_err().to_string();
        assert!(
            e.contains("missing.obj") && e.contains("No such file"),
            "{e}"
        );
    }
}
