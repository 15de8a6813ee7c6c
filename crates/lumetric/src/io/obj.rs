//! Wavefront OBJ meshes with per-vertex grey colour.
//!
//! Each vertex is `v x y z r g b` with `r = g = b` the intensity clamped to
//! 0..=1 (the vertex-colour extension MeshLab, CloudCompare and Blender read);
//! each triangle is `f a b c` with 1-based indices.

use std::io::Write;
use std::path::Path;

use super::{write_atomic, IoError};
use crate::cloud::Mesh;

/// Writes a mesh as OBJ (atomically). A non-finite vertex or a face index past the
/// vertex count is an error; a non-finite intensity is written as 0.
pub fn write_mesh_obj(path: &Path, mesh: &Mesh) -> Result<(), IoError> {
    let n = mesh.vertices.len();
    if mesh.intensity.len() != n {
        return Err(IoError::bad_data(path, format!("{} intensities for {n} vertices", mesh.intensity.len())));
    }
    if let Some(i) = mesh.vertices.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(IoError::bad_data(path, format!("vertex {i} is {:?}, expected finite", mesh.vertices[i])));
    }
    super::ply::check_faces(path, mesh)?;
    write_atomic(path, |w| {
        writeln!(w, "# lumetric mesh: millimetres, camera frame (x right, y down, z forward)")?;
        writeln!(w, "# {n} vertices, {} triangles", mesh.faces.len())?;
        for (p, &i) in mesh.vertices.iter().zip(&mesh.intensity) {
            let g = if i.is_finite() { i.clamp(0.0, 1.0) } else { 0.0 };
            writeln!(w, "v {} {} {} {g} {g} {g}", p[0], p[1], p[2])?;
        }
        for f in &mesh.faces {
            writeln!(w, "f {} {} {}", u64::from(f[0]) + 1, u64::from(f[1]) + 1, u64::from(f[2]) + 1)?;
        }
        Ok(())
    })
}

/// Reads the vertices (`v`, with optional colour: its red becomes the intensity, else 0)
/// and faces (`f`, polygons split into fans; `a/b/c` and negative indices accepted)
/// of an OBJ file. Other statements are skipped.
pub fn read_obj(path: &Path) -> Result<Mesh, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::read(path, e))?;
    parse_obj(&text).map_err(|reason| IoError::corrupt(path, "OBJ", reason))
}

fn parse_obj(text: &str) -> Result<Mesh, String> {
    let mut mesh = Mesh::default();
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let mut words = line.split_ascii_whitespace();
        match words.next() {
            Some("v") => {
                let nums = words
                    .map(|w| w.parse::<f32>().map_err(|_| format!("line {ln}: '{w}' is not a number")))
                    .collect::<Result<Vec<_>, _>>()?;
                if nums.len() < 3 {
                    return Err(format!("line {ln}: vertex has {} coordinates, expected 3", nums.len()));
                }
                mesh.vertices.push([nums[0], nums[1], nums[2]]);
                mesh.intensity.push(if nums.len() >= 6 { nums[3] } else { 0.0 });
            }
            Some("f") => {
                let n = mesh.vertices.len() as i64;
                let idx = words
                    .map(|w| {
                        let first = w.split('/').next().unwrap_or("");
                        let i: i64 = first.parse().map_err(|_| format!("line {ln}: '{w}' is not a vertex index"))?;
                        let i = if i < 0 { n + i } else { i - 1 };
                        if (0..n).contains(&i) {
                            Ok(i as u32)
                        } else {
                            Err(format!("line {ln}: index {first} outside 1..={n}"))
                        }
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                if idx.len() < 3 {
                    return Err(format!("line {ln}: face has {} vertices, expected at least 3", idx.len()));
                }
                for k in 1..idx.len() - 1 {
                    mesh.faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_round_trips_through_obj() {
        let mesh = Mesh {
            vertices: vec![[0.0, 0.0, 10.0], [1.25, 0.0, 10.0], [0.0, -1.0, 1e-3], [7.0, 8.0, 9.0]],
            intensity: vec![0.0, 0.25, 1.0, 0.75],
            faces: vec![[0, 1, 2], [2, 1, 3]],
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.obj");
        write_mesh_obj(&p, &mesh).unwrap();
        assert_eq!(read_obj(&p).unwrap(), mesh);
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("\nv 1.25 0 10 0.25 0.25 0.25\n"), "{text}");
        assert!(text.ends_with("f 1 2 3\nf 3 2 4\n"), "{text}");
    }

    #[test]
    fn parses_slashes_negative_indices_and_quads() {
        let m = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 -1/1\n").unwrap();
        assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.intensity, vec![0.0; 4]);
        assert!(parse_obj("v 0 0 0\nf 1 2 3\n").unwrap_err().contains("line 2: index 2 outside 1..=1"));
        assert!(parse_obj("v 0 zero 0\n").unwrap_err().contains("line 1"));
    }

    #[test]
    fn bad_faces_are_write_errors() {
        let mesh = Mesh { vertices: vec![[0.0; 3]], intensity: vec![0.0], faces: vec![[0, 0, 1]] };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.obj");
        assert!(write_mesh_obj(&p, &mesh).unwrap_err().to_string().contains("bad.obj: cannot write: face 0"));
        assert!(!p.exists());
    }
}
