//! Wavefront OBJ meshes with per-vertex colour, normals and a texture.
//!
//! Each vertex is `v x y z r g b` (the vertex-colour extension MeshLab,
//! CloudCompare and Blender read) with `r g b` the mesh's colour in 0..=1 when it
//! has one, else `r = g = b` the intensity clamped to 0..=1. The mesh's vertices are
//! written exactly as they are, in order, so OBJ index `k + 1` is PLY vertex `k`.
//! Normals are `vn` lines (one per vertex, same order) when the mesh has them.
//! [`write_mesh_obj_textured`] adds `vt` texture coordinates from each vertex's camera
//! pixel and a material file naming a PNG texture. Each triangle is `f a b c`
//! (`a/a/a` with texture and normals, `a//a` with normals only, `a/a` with texture
//! only), 1-based.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{write_atomic, IoError};
use crate::cloud::Mesh;
use crate::image::Image;

/// The image a textured OBJ shows, the camera's size (pixel `(x, y)` of a vertex is
/// texel `(x, y)`).
#[derive(Debug, Clone, Copy)]
pub enum ObjTexture<'a> {
    /// A grey image in any unit (e.g. white − black in grey levels): written as 8-bit grey
    /// scaled so that its 99.5th percentile of finite positive values is white (NaN: black).
    Intensity(&'a Image<f32>),
    /// A colour image (8-bit RGB), written as it is.
    Rgb(&'a Image<[u8; 3]>),
}

impl ObjTexture<'_> {
    fn size(&self) -> (usize, usize) {
        match self {
            ObjTexture::Intensity(i) => i.size(),
            ObjTexture::Rgb(i) => i.size(),
        }
    }
}

/// The files [`write_mesh_obj_textured`] wrote beside each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TexturedObj {
    /// The OBJ file (the `path` given).
    pub obj: PathBuf,
    /// The material file, `STEM.mtl`.
    pub mtl: PathBuf,
    /// The texture, `STEM_texture.png`.
    pub texture: PathBuf,
}

/// Writes a mesh as OBJ (atomically). A non-finite vertex or a face index past the
/// vertex count is an error; a non-finite intensity is written as 0.
pub fn write_mesh_obj(path: &Path, mesh: &Mesh) -> Result<(), IoError> {
    write_mesh_obj_in(path, mesh, "millimetres")
}

/// [`write_mesh_obj`] with the length unit named in the header comment (e.g. `cm`).
pub fn write_mesh_obj_in(path: &Path, mesh: &Mesh, unit: &str) -> Result<(), IoError> {
    check(path, mesh)?;
    write_obj(path, mesh, unit, None)
}

/// Writes a mesh as OBJ with a texture: `path` (e.g. `mesh.obj`), `STEM.mtl` and
/// `STEM_texture.png` beside it, each atomically. Each vertex's texture coordinate is
/// its camera pixel's centre, `u = (x + 0.5) / W`, `v = 1 − (y + 0.5) / H` (OBJ's v
/// grows upwards), so the mesh needs one camera pixel per vertex, each inside the
/// texture.
pub fn write_mesh_obj_textured(
    path: &Path,
    mesh: &Mesh,
    texture: ObjTexture<'_>,
    unit: &str,
) -> Result<TexturedObj, IoError> {
    check(path, mesh)?;
    let n = mesh.vertices.len();
    if mesh.pixel.len() != n {
        return Err(IoError::bad_data(
            path,
            format!("{} camera pixels for {n} vertices: a textured OBJ needs one per vertex", mesh.pixel.len()),
        ));
    }
    let (w, h) = texture.size();
    if w == 0 || h == 0 {
        return Err(IoError::bad_data(path, format!("the texture is {w}x{h}, expected at least 1x1")));
    }
    if let Some((k, p)) =
        mesh.pixel.iter().enumerate().find(|(_, p)| {
            usize::try_from(p[0]).map_or(true, |x| x >= w) || usize::try_from(p[1]).map_or(true, |y| y >= h)
        })
    {
        return Err(IoError::bad_data(
            path,
            format!("vertex {k}'s camera pixel ({}, {}) is outside the {w}x{h} texture", p[0], p[1]),
        ));
    }
    let stem = path.file_stem().map_or_else(|| "mesh".into(), |s| s.to_string_lossy().into_owned());
    let files = TexturedObj {
        obj: path.to_path_buf(),
        mtl: path.with_file_name(format!("{stem}.mtl")),
        texture: path.with_file_name(format!("{stem}_texture.png")),
    };
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    match texture {
        ObjTexture::Rgb(img) => super::write_rgb_image(&files.texture, img)?,
        ObjTexture::Intensity(img) => super::write_png_u8(&files.texture, &grey_texture(img))?,
    }
    let tex_name = name(&files.texture);
    write_atomic(&files.mtl, |m| {
        writeln!(m, "# lumetric mesh material: the camera image as texture")?;
        writeln!(m, "newmtl lumetric_texture\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {tex_name}")
    })?;
    write_obj(path, mesh, unit, Some((&name(&files.mtl), (w, h))))?;
    Ok(files)
}

/// An intensity image as 8-bit grey: its 99.5th percentile of finite positive values is 255.
fn grey_texture(img: &Image<f32>) -> Image<u8> {
    let mut v: Vec<f32> = img.as_slice().iter().copied().filter(|x| x.is_finite() && *x > 0.0).collect();
    let scale = if v.is_empty() {
        0.0
    } else {
        let k = ((v.len() - 1) as f64 * 0.995).round() as usize;
        let (_, &mut p, _) = v.select_nth_unstable_by(k, f32::total_cmp);
        255.0 / p
    };
    img.map(|&x| if x.is_finite() { (x * scale).clamp(0.0, 255.0).round() as u8 } else { 0 })
}

/// Checks the per-vertex fields, the coordinates and the faces of a mesh to write.
fn check(path: &Path, mesh: &Mesh) -> Result<(), IoError> {
    let n = mesh.vertices.len();
    if mesh.intensity.len() != n {
        return Err(IoError::bad_data(path, format!("{} intensities for {n} vertices", mesh.intensity.len())));
    }
    for (what, len) in [("colours", mesh.colour.len()), ("normals", mesh.normals.len())] {
        if len != 0 && len != n {
            return Err(IoError::bad_data(path, format!("{len} {what} for {n} vertices, expected one each or none")));
        }
    }
    if let Some(i) = mesh.vertices.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        let [x, y, z] = mesh.vertices[i];
        return Err(IoError::bad_data(path, format!("vertex {i} is ({x}, {y}, {z}), expected finite")));
    }
    if let Some(i) = mesh.normals.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        let [x, y, z] = mesh.normals[i];
        return Err(IoError::bad_data(path, format!("normal {i} is ({x}, {y}, {z}), expected finite")));
    }
    super::ply::check_faces(path, mesh)
}

/// Writes the OBJ text; `material` is the MTL file name and the texture size for `vt` lines.
fn write_obj(path: &Path, mesh: &Mesh, unit: &str, material: Option<(&str, (usize, usize))>) -> Result<(), IoError> {
    let unit = unit.replace(['\n', '\r'], " ");
    let n = mesh.vertices.len();
    write_atomic(path, |w| {
        writeln!(w, "# lumetric mesh: {unit}, camera frame (x right, y down, z forward)")?;
        writeln!(w, "# {n} vertices, {} triangles", mesh.faces.len())?;
        if let Some((mtl, _)) = material {
            writeln!(w, "mtllib {mtl}")?;
        }
        for (k, (p, &i)) in mesh.vertices.iter().zip(&mesh.intensity).enumerate() {
            if let Some(c) = mesh.colour.get(k) {
                let [r, g, b] = c.map(|v| f32::from(v) / 255.0);
                writeln!(w, "v {} {} {} {r} {g} {b}", p[0], p[1], p[2])?;
            } else {
                let g = if i.is_finite() { i.clamp(0.0, 1.0) } else { 0.0 };
                writeln!(w, "v {} {} {} {g} {g} {g}", p[0], p[1], p[2])?;
            }
        }
        for nv in &mesh.normals {
            writeln!(w, "vn {} {} {}", nv[0], nv[1], nv[2])?;
        }
        if let Some((_, (tw, th))) = material {
            let (tw, th) = (tw as f64, th as f64);
            for px in &mesh.pixel {
                let u = (f64::from(px[0]) + 0.5) / tw;
                let v = 1.0 - (f64::from(px[1]) + 0.5) / th;
                writeln!(w, "vt {} {}", u as f32, v as f32)?;
            }
            writeln!(w, "usemtl lumetric_texture")?;
        }
        let (vt, vn) = (material.is_some(), !mesh.normals.is_empty());
        for f in &mesh.faces {
            let [a, b, c] = f.map(|v| u64::from(v) + 1);
            match (vt, vn) {
                (false, false) => writeln!(w, "f {a} {b} {c}")?,
                (true, false) => writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}")?,
                (false, true) => writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?,
                (true, true) => writeln!(w, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?,
            }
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

    fn gridded() -> Mesh {
        Mesh {
            vertices: vec![[0.0, 0.0, 10.0], [1.0, 0.0, 10.0], [0.0, 1.0, 10.0], [1.0, 1.0, 10.5]],
            intensity: vec![0.0, 0.25, 0.5, 1.0],
            faces: vec![[0, 2, 1], [1, 2, 3]],
            pixel: vec![[0, 0], [3, 0], [0, 1], [3, 1]],
            normals: vec![[0.0, 0.0, -1.0]; 4],
            ..Mesh::default()
        }
    }

    #[test]
    fn normals_are_vn_lines_and_faces_name_them() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("n.obj");
        write_mesh_obj(&p, &gridded()).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.lines().filter(|l| *l == "vn 0 0 -1").count(), 4, "{text}");
        assert!(text.ends_with("f 1//1 3//3 2//2\nf 2//2 3//3 4//4\n"), "{text}");
        assert!(!text.contains("vt ") && !text.contains("mtllib"), "{text}");
        // The reader reads the same vertices and faces, whatever the slashes.
        let back = read_obj(&p).unwrap();
        assert_eq!((back.vertices, back.faces), (gridded().vertices, gridded().faces));
        let mut bad = gridded();
        bad.normals.pop();
        let e = write_mesh_obj(&p, &bad).unwrap_err().to_string();
        assert!(e.contains("3 normals for 4 vertices, expected one each or none"), "{e}");
        bad.normals = vec![[f32::NAN, 0.0, 1.0]; 4];
        let e = write_mesh_obj(&p, &bad).unwrap_err().to_string();
        assert!(e.contains("normal 0 is (NaN, 0, 1), expected finite"), "{e}");
    }

    #[test]
    fn textured_obj_has_pixel_centre_uvs_a_material_and_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("mesh.obj");
        let tex = Image::from_fn(4, 2, |x, y| if x == 2 { f32::NAN } else { (x + 4 * y) as f32 * 10.0 });
        let files = write_mesh_obj_textured(&p, &gridded(), ObjTexture::Intensity(&tex), "millimetres").unwrap();
        assert_eq!(files.mtl, dir.path().join("mesh.mtl"));
        assert_eq!(files.texture, dir.path().join("mesh_texture.png"));
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("\nmtllib mesh.mtl\n") && text.contains("\nusemtl lumetric_texture\n"), "{text}");
        // Pixel (0, 0) of 4x2 is u = 0.5/4, v = 1 - 0.5/2; pixel (3, 1) is u = 3.5/4, v = 1 - 1.5/2.
        assert!(text.contains("\nvt 0.125 0.75\nvt 0.875 0.75\nvt 0.125 0.25\nvt 0.875 0.25\n"), "{text}");
        assert!(text.ends_with("f 1/1/1 3/3/3 2/2/2\nf 2/2/2 3/3/3 4/4/4\n"), "{text}");
        let mtl = std::fs::read_to_string(&files.mtl).unwrap();
        assert!(mtl.contains("\nmap_Kd mesh_texture.png\n"), "{mtl}");
        let png = image::open(&files.texture).unwrap().into_luma8();
        assert_eq!(png.dimensions(), (4, 2));
        // The 99.5th percentile of 10..70 (NaN and 0 left out) is 70: white; 40 is 146; NaN is black.
        let at = |x, y| png.get_pixel(x, y).0[0];
        assert_eq!((at(3, 1), at(2, 0), at(0, 0), at(0, 1)), (255, 0, 0, 146));
        let rgb = Image::new(4, 2, [10u8, 20, 30]);
        let mut m = gridded();
        m.normals.clear();
        write_mesh_obj_textured(&p, &m, ObjTexture::Rgb(&rgb), "mm").unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.ends_with("f 1/1 3/3 2/2\nf 2/2 3/3 4/4\n"), "{text}");
        assert_eq!(crate::io::read_colour(&files.texture).unwrap().unwrap()[(1, 1)], [10, 20, 30]);
    }

    #[test]
    fn textured_obj_needs_a_pixel_per_vertex_inside_the_texture() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.obj");
        let tex = Image::new(4, 2, 1.0f32);
        let mut m = gridded();
        m.pixel[3] = [4, 1];
        let e = write_mesh_obj_textured(&p, &m, ObjTexture::Intensity(&tex), "mm").unwrap_err().to_string();
        assert!(e.contains("t.obj: cannot write: vertex 3's camera pixel (4, 1) is outside the 4x2 texture"), "{e}");
        m.pixel.clear();
        let e = write_mesh_obj_textured(&p, &m, ObjTexture::Intensity(&tex), "mm").unwrap_err().to_string();
        assert!(e.contains("0 camera pixels for 4 vertices: a textured OBJ needs one per vertex"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing is written on error");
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
