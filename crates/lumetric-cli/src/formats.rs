//! The 3D file formats `reconstruct --formats` and `demo` write beside cloud.ply and mesh.ply.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use lumetric::cloud::{Mesh, PointCloud};
use lumetric::io::obj::ObjTexture;

/// A format of `--formats`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CloudFormat {
    /// cloud.ply and mesh.ply (always written).
    Ply,
    /// mesh.obj with mesh.mtl and mesh_texture.png (the camera image as texture).
    Obj,
    /// cloud.e57 (ASTM E57, metres).
    E57,
    /// cloud.las (LAS 1.4, metres).
    Las,
    /// cloud.laz (compressed LAS, metres).
    Laz,
}

/// Writes the cloud in each of `formats` that is a cloud format (E57, LAS, LAZ) and
/// returns the names written. `metres_per_unit` is the size of the cloud's length unit in
/// metres, `None` when the unit has no known size (then E57/LAS/LAZ are refused:
/// both hold metres). `unit` names the unit in that message.
pub fn write_clouds(
    join: &dyn Fn(&str) -> PathBuf,
    cloud: &PointCloud,
    formats: &[CloudFormat],
    metres_per_unit: Option<f64>,
    unit: &str,
    description: &str,
) -> Result<Vec<String>> {
    let mut names = Vec::new();
    for &f in formats {
        let name = match f {
            CloudFormat::E57 => "cloud.e57",
            CloudFormat::Las => "cloud.las",
            CloudFormat::Laz => "cloud.laz",
            CloudFormat::Ply | CloudFormat::Obj => continue,
        };
        if names.iter().any(|n| n == name) {
            continue;
        }
        let Some(m) = metres_per_unit else {
            bail!(
                "--formats {}: the rig's unit '{unit}' has no known size in metres, and {name} holds metres; give the rig in mm, cm, m, um or in (or squares with a known size)",
                name.trim_start_matches("cloud.")
            );
        };
        let path = join(name);
        match f {
            CloudFormat::E57 => lumetric::io::e57::write_cloud_e57(&path, cloud, m, description)?,
            CloudFormat::Las => lumetric::io::las::write_cloud_las(&path, cloud, m, false)?,
            _ => lumetric::io::las::write_cloud_las(&path, cloud, m, true)?,
        }
        names.push(name.to_string());
    }
    Ok(names)
}

/// Writes mesh.obj: textured with `rgb` (a colour capture's texture) or else `grey` (white −
/// black) when the mesh has a camera pixel per vertex and the image is the camera's size,
/// else untextured. Returns the names written.
pub fn write_obj(
    join: &dyn Fn(&str) -> PathBuf,
    mesh: &Mesh,
    rgb: Option<&lumetric::io::RgbImage>,
    grey: &lumetric::Image<f32>,
    unit_text: &str,
) -> Result<Vec<String>> {
    let path = join("mesh.obj");
    let fits = |(w, h): (usize, usize)| {
        mesh.pixel.len() == mesh.vertices.len()
            && mesh
                .pixel
                .iter()
                .all(|p| usize::try_from(p[0]).is_ok_and(|x| x < w) && usize::try_from(p[1]).is_ok_and(|y| y < h))
    };
    let texture = match rgb {
        Some(c) if fits(c.size()) => Some(ObjTexture::Rgb(c)),
        _ if fits(grey.size()) => Some(ObjTexture::Intensity(grey)),
        _ => None,
    };
    let Some(texture) = texture else {
        lumetric::io::obj::write_mesh_obj_in(&path, mesh, unit_text)?;
        return Ok(vec!["mesh.obj".into()]);
    };
    let files = lumetric::io::obj::write_mesh_obj_textured(&path, mesh, texture, unit_text)?;
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(vec![name(&files.obj), name(&files.mtl), name(&files.texture)])
}
