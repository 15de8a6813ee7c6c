//! Wavefront OBJ meshes with per-vertex colour.
//!
//! Each vertex is `v x y z r g b` (the vertex-colour extension MeshLab,
//! CloudCompare and Blender read) with `r g b` the mesh's colour in 0..=1 when it
//! has one, else `r = g = b` the intensity clamped to 0..=1;
//! each triangle is `f a b c` with 1-based indices.

use std::io::Write;
use std::path::Path;

use super::{write_atomic, IoError};
use crate::cloud::Mesh;

/// Writes a mesh as OBJ (atomically). A non-finite vertex or a face index past the
/// vertex count is an error; a non-finite intensity is written as 0.
pub fn write_mesh_obj(path: &Path, mesh: &Mesh) -> Result<(), IoError> {
    write_mesh_obj_in(path, mesh, "millimetres")
}

/// [`write_mesh_obj`] with the length unit named in the header comment (e.g. `cm`).
pub fn write_mesh_obj_in(path: &Path, mesh: &Mesh, unit: &str) -> Result<(), IoError> {
    let unit = unit.replace(['\n', '\r'], " ");
    let n = mesh.vertices.len();
    if mesh.intensity.len() != n {
        return Err(IoError::bad_data(path, format!("{} intensities for {n} vertices", mesh.intensity.len())));
    }
    if !mesh.colour.is_empty() && mesh.colour.len() != n {
        return Err(IoError::bad_data(
            path,
            format!("{} colours for {n} vertices, expected one each or none", mesh.colour.len()),
        ));
    }
    if let Some(i) = mesh.vertices.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(IoError::bad_data(path, format!("vertex {i} is {:?}, expected finite", mesh.vertices[i])));
    }
    super::ply::check_faces(path, mesh)?;
    write_atomic(path, |w| {
        writeln!(w, "# lumetric mesh: {unit}, camera frame (x right, y down, z forward)")?;
        writeln!(w, "# {n} vertices, {} triangles", mesh.faces.len())?;
        for (k, (p, &i)) in mesh.vertices.iter().zip(&mesh.intensity).enumerate() {
            if let Some(c) = mesh.colour.get(k) {
                let [r, g, b] = c.map(|v| f32::from(v) / 255.0);
                writeln!(w, "v {} {} {} {r} {g} {b}", p[0], p[1], p[2])?;
            } else {
                let g = if i.is_finite() { i.clamp(0.0, 1.0) } else { 0.0 };
                writeln!(w, "v {} {} {} {g} {g} {g}", p[0], p[1], p[2])?;
            }
        }
        for f in &mesh.faces {
            writeln!(w, "f {} {} {}", u64::from(f[0]) + 1, u64::from(f[1]) + 1, u64::from(f[2]) + 1)?;
        }
        Ok(())
    })
}

/// Reads the vertices (`v`, with optional colour: its red becomes the intensity, else 0)
/// and faces (`f`, polygons split into fans; `a/b/c` and negative indices accepted)
/// of an OBJ file. Other statements are skipped. The file is read through
/// [`crate::limits::read_text`] (size-checked); a coordinate that is not a finite number,
/// or an index outside the vertices read so far, is an error naming the line.
pub fn read_obj(path: &Path) -> Result<Mesh, IoError> {
    let text = crate::limits::read_text(path)?;
    parse_obj_text(&text, path)
}

/// [`read_obj`] on text already read; `source` names it in errors. The entry point for
/// OBJ text that is not in a file (and for fuzzing).
pub fn parse_obj_text(text: &str, source: &Path) -> Result<Mesh, IoError> {
    let len = u64::try_from(text.len()).unwrap_or(u64::MAX);
    crate::limits::check(&source.display().to_string(), len, crate::limits::Limit::TextBytes)?;
    parse_obj(text).map_err(|reason| IoError::corrupt(source, "OBJ", reason))
}

/// At most 40 characters of a word, for messages.
fn short(w: &str) -> String {
    match w.char_indices().nth(40) {
        None => w.to_string(),
        Some((cut, _)) => format!("{}…", &w[..cut]),
    }
}

fn parse_obj(text: &str) -> Result<Mesh, String> {
    let mut mesh = Mesh::default();
    for (ln, line) in text.lines().enumerate() {
        let ln = ln + 1;
        let mut words = line.split_ascii_whitespace();
        match words.next() {
            Some("v") => {
                let nums = words
                    .map(|w| match w.parse::<f32>() {
                        Ok(v) if v.is_finite() => Ok(v),
                        _ => Err(format!("line {ln}: '{}' is not a finite number", short(w))),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                if nums.len() < 3 {
                    return Err(format!("line {ln}: vertex has {} coordinates, expected 3", nums.len()));
                }
                mesh.vertices.push([nums[0], nums[1], nums[2]]);
                mesh.intensity.push(if nums.len() >= 6 { nums[3] } else { 0.0 });
            }
            Some("f") => {
                let n = i64::try_from(mesh.vertices.len()).unwrap_or(i64::MAX);
                let idx = words
                    .map(|w| {
                        let first = w.split('/').next().unwrap_or("");
                        let bad = || format!("line {ln}: '{}' is not a vertex index", short(w));
                        let i: i64 = first.parse().map_err(|_| bad())?;
                        let i = if i < 0 { n.checked_add(i) } else { i.checked_sub(1) };
                        match i.filter(|i| (0..n).contains(i)).map(u32::try_from) {
                            Some(Ok(i)) => Ok(i),
                            _ => Err(format!("line {ln}: index {} outside 1..={n}", short(first))),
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
            ..Mesh::default()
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
    fn non_finite_coordinates_and_wrapping_indices_are_refused() {
        for bad in ["nan", "inf", "-inf", "1e39"] {
            let e = parse_obj(&format!("v 0 0 0\nv 1 {bad} 0\n")).unwrap_err();
            assert!(e.starts_with("line 2: '") && e.contains("not a finite number"), "{bad}: {e}");
        }
        // i64::MIN + n would wrap without checked arithmetic; 2^32 + 1 would wrap as u32.
        let three = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        for idx in ["-9223372036854775808", "4294967297", "0", "-4"] {
            let e = parse_obj(&format!("{three}f 1 2 {idx}\n")).unwrap_err();
            assert!(e.starts_with("line 4: index") && e.contains("outside 1..=3"), "{idx}: {e}");
        }
        let e = parse_obj(&format!("{three}f 1 2 99999999999999999999999\n")).unwrap_err();
        assert!(e.contains("line 4") && e.contains("not a vertex index"), "{e}");
        let long = "x".repeat(10_000);
        let e = parse_obj(&format!("v 0 {long} 0\n")).unwrap_err();
        assert!(e.len() < 100, "{e}");
    }

    #[test]
    fn read_obj_checks_the_size_and_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.obj");
        std::fs::write(&p, "v 0 0 0\nv nan 0 0\n").unwrap();
        let e = read_obj(&p).unwrap_err().to_string();
        assert!(e.contains("m.obj: corrupt or truncated OBJ file: line 2"), "{e}");
        std::fs::write(&p, [b'v', b' ', 0xff, b'\n']).unwrap();
        assert!(read_obj(&p).unwrap_err().to_string().contains("not UTF-8"));
        assert_eq!(parse_obj_text("v 0 0 0\nv 1 0 0\n", &p).unwrap().vertices.len(), 2);
    }

    #[test]
    fn bad_faces_are_write_errors() {
        let mesh = Mesh { vertices: vec![[0.0; 3]], intensity: vec![0.0], faces: vec![[0, 0, 1]], ..Mesh::default() };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.obj");
        assert!(write_mesh_obj(&p, &mesh).unwrap_err().to_string().contains("bad.obj: cannot write: face 0"));
        assert!(!p.exists());
    }
}
