//! Fuzz targets of the mesh readers (OBJ, STL binary and ASCII): mutations of a valid
//! mesh load or fail with an error naming the file, and a mesh that loads is usable.

use std::fmt::Write as _;

use nmf_core::Object;
use nmf_core::fuzz::{config, mutations};
use proptest::prelude::*;

fn obj_text() -> Vec<u8> {
    let o = Object::builtin("box_b").unwrap();
    let mut s = String::new();
    for v in o.vertices() {
        writeln!(s, "v {} {} {}", v.x, v.y, v.z).unwrap();
    }
    for t in o.triangles() {
        writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    s.into_bytes()
}

fn stl_binary() -> Vec<u8> {
    let o = Object::builtin("box_b").unwrap();
    let triangles: Vec<stl_io::Triangle> = o
        .triangles()
        .iter()
        .map(|t| stl_io::Triangle {
            normal: stl_io::Vector::new([0.0; 3]),
            vertices: t.map(|i| {
                let p = o.vertices()[i as usize];
                stl_io::Vector::new([p.x as f32, p.y as f32, p.z as f32])
            }),
        })
        .collect();
    let mut bytes = Vec::new();
    stl_io::write_stl(&mut bytes, triangles.iter()).unwrap();
    bytes
}

fn stl_ascii() -> Vec<u8> {
    let o = Object::builtin("box_b").unwrap();
    let mut s = String::from("solid box\n");
    for t in o.triangles() {
        s += "facet normal 0 0 0\nouter loop\n";
        for &i in t {
            let p = o.vertices()[i as usize];
            writeln!(s, "vertex {} {} {}", p.x, p.y, p.z).unwrap();
        }
        s += "endloop\nendfacet\n";
    }
    s += "endsolid box\n";
    s.into_bytes()
}

/// Loads `bytes` as `name`; an error must name the file, a loaded mesh must be finite and
/// give its volume and a surface sample.
fn load(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    match Object::load(&path, 1.0) {
        Ok(o) => {
            prop_assert!(
                o.vertices()
                    .iter()
                    .all(|v| v.coords.iter().all(|c| c.is_finite()))
            );
            prop_assert!(o.volume().is_finite());
            prop_assert!(o.sample_surface(16, 0).is_ok());
        }
        Err(e) => prop_assert!(e.to_string().contains(name), "{e}"),
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn obj_files(bytes in mutations(obj_text())) {
        load("mesh.obj", &bytes)?;
    }

    #[test]
    fn binary_stl_files(bytes in mutations(stl_binary())) {
        load("mesh.stl", &bytes)?;
    }

    #[test]
    fn ascii_stl_files(bytes in mutations(stl_ascii())) {
        load("mesh.stl", &bytes)?;
    }
}
