//! `lumetric reconstruct`: correspondence maps + a calibrated rig → cloud, mesh, depth.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use lumetric::capture::manifest::Manifest;
use lumetric::codec::{Correspondence, Status};
use lumetric::frames::Frame;
use lumetric::geom::rig::Rig;
use lumetric::geom::triangulate::{self, depth_image, MeshOptions, Method, TriangulateOptions};
use lumetric::image::Image;
use lumetric::io::ply::{write_cloud_ply, write_mesh_ply, PlyFormat};
use lumetric::io::preview::{write_preview, PreviewOptions};
use serde_json::json;

use crate::outdir::{has_output, OutDir};
use crate::util::{parse_size, positive, write_json};

/// Triangulation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Midpoint of the two rays when rows and columns were decoded, else column plane.
    Auto,
    /// Camera ray ∩ projector column plane.
    Column,
    /// Midpoint of the camera and projector rays.
    Midpoint,
}

/// Options of `lumetric reconstruct`.
#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Folder written by `lumetric decode` (proj_x.tiff, proj_y.tiff, status.png, texture.tiff, capture.toml).
    pub decoded: PathBuf,
    /// Calibrated rig: lumetric TOML, or OpenCV FileStorage YAML/XML (SLMaster or stereoCalibrate keys);
    /// with --camera2, a two-camera rig TOML (`calibrate stereo` writes rig2.toml).
    #[arg(long)]
    pub rig: PathBuf,
    /// Camera 2's decoded folder of the same projection: match the two cameras by projector
    /// code and triangulate between them (DECODED is camera 1's).
    #[arg(long, value_name = "DECODED2")]
    pub camera2: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Triangulation method.
    #[arg(long, value_enum, default_value = "auto")]
    pub method: MethodArg,
    /// Projector size WxH, when the rig file does not hold it.
    #[arg(long, value_parser = parse_size)]
    pub projector_size: Option<(u32, u32)>,
    /// Midpoint: largest gap between the two rays, mm.
    #[arg(long, default_value_t = 1.0)]
    pub max_ray_gap_mm: f64,
    /// Nearest and farthest accepted depth, mm, as MIN,MAX.
    #[arg(long, value_delimiter = ',')]
    pub z_range_mm: Option<Vec<f64>>,
    /// Mesh: drop triangles with an edge longer than this many pixel footprints.
    #[arg(long, default_value_t = 4.0)]
    pub max_edge_ratio: f64,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
    /// Also write the mesh as OBJ.
    #[arg(long)]
    pub obj: bool,
}

/// A map of the decode folder, when the run recorded in the folder wrote it (a stale
/// file of an earlier run, or one dropped in by hand, is not read).
fn read_optional_map(dir: &Path, name: &str) -> Result<Option<Image<f32>>> {
    let p = dir.join(name);
    if has_output(dir, name) {
        Ok(Some(lumetric::io::read_tiff_f32(&p)?))
    } else {
        Ok(None)
    }
}

/// The colour texture `lumetric decode` wrote for a colour capture, if its last run wrote one.
fn read_texture_rgb(dir: &Path) -> Result<Option<lumetric::io::RgbImage>> {
    if !has_output(dir, "texture_rgb.png") {
        return Ok(None);
    }
    let p = dir.join("texture_rgb.png");
    lumetric::io::read_colour(&p)?
        .map(Some)
        .with_context(|| format!("{}: grey, expected the colour texture `lumetric decode` writes", p.display()))
}

/// Reads the maps `lumetric decode` wrote back into a correspondence.
pub fn read_correspondence(dir: &Path) -> Result<Correspondence> {
    let manifest_path = dir.join("capture.toml");
    if !manifest_path.is_file() {
        bail!("{}: missing, expected the folder `lumetric decode` wrote", manifest_path.display());
    }
    let text = lumetric::limits::read_text(&manifest_path)?;
    // The frames it lists stay where the capture was; they are not read here.
    let manifest = Manifest::parse_with(&text, &manifest_path.display().to_string(), true)?;
    let proj_x = read_optional_map(dir, "proj_x.tiff")?;
    let proj_y = read_optional_map(dir, "proj_y.tiff")?;
    if proj_x.is_none() && proj_y.is_none() {
        bail!("{}: neither proj_x.tiff nor proj_y.tiff, expected the maps `lumetric decode` writes", dir.display());
    }
    let status_path = dir.join("status.png");
    let status = match lumetric::io::read_frame(&status_path)? {
        Frame::U8(s) => s,
        Frame::U16(_) => {
            bail!("{}: 16-bit, expected the 8-bit status codes `lumetric decode` writes", status_path.display())
        }
    };
    let size = status.size();
    let texture = read_optional_map(dir, "texture.tiff")?.unwrap_or_else(|| Image::new(size.0, size.1, 1.0));
    let quality = read_optional_map(dir, "quality.tiff")?.unwrap_or_else(|| Image::new(size.0, size.1, 0.0));
    for (name, m) in [("proj_x.tiff", &proj_x), ("proj_y.tiff", &proj_y), ("texture.tiff", &Some(texture.clone()))] {
        if let Some(m) = m {
            if m.size() != size {
                bail!(
                    "{}: {}x{}, status.png is {}x{}",
                    dir.join(name).display(),
                    m.width(),
                    m.height(),
                    size.0,
                    size.1
                );
            }
        }
    }
    if let Some(bad) = status.as_slice().iter().find(|&&s| Status::from_code(s).is_none()) {
        bail!("{}: status code {bad} is not one lumetric writes (0..=6)", status_path.display());
    }
    // A valid pixel must hold a finite projector coordinate.
    for (name, m) in [("proj_x.tiff", &proj_x), ("proj_y.tiff", &proj_y)] {
        if let Some(m) = m {
            let bad = m
                .as_slice()
                .iter()
                .zip(status.as_slice())
                .filter(|&(v, &s)| s == Status::Valid as u8 && !v.is_finite())
                .count();
            if bad > 0 {
                bail!(
                    "{}: {bad} pixels that status.png marks valid hold no finite coordinate, expected the maps `lumetric decode` writes",
                    dir.join(name).display()
                );
            }
        }
    }
    let [pw, ph] = manifest.codec.projector;
    Ok(Correspondence { proj_x, proj_y, status, quality, texture, projector_size: (pw, ph) })
}

/// Runs `lumetric reconstruct`.
pub fn run(args: &ReconstructArgs) -> Result<()> {
    if let Some(decoded2) = &args.camera2 {
        return crate::reconstruct_stereo::run(args, decoded2);
    }
    let t0 = std::time::Instant::now();
    positive("--max-ray-gap-mm", args.max_ray_gap_mm)?;
    positive("--max-edge-ratio", args.max_edge_ratio)?;
    let z_range_mm = match args.z_range_mm.as_deref() {
        Some(&[a, b]) if a.is_finite() && a >= 0.0 && b > a => (a, b),
        Some(v) => bail!(
            "--z-range-mm {}: expected MIN,MAX in mm with 0 <= MIN < MAX",
            v.iter().map(ToString::to_string).collect::<Vec<_>>().join(",")
        ),
        None => (0.0, f64::INFINITY),
    };
    let out = OutDir::new(&args.out, &[&args.decoded, &args.rig])?;
    let corr = read_correspondence(&args.decoded)?;
    let rig = Rig::load_with(&args.rig, args.projector_size.or(Some(corr.projector_size)))?;
    let method = match args.method {
        MethodArg::Auto => Method::Auto,
        MethodArg::Column => Method::Column,
        MethodArg::Midpoint => Method::Midpoint,
    };
    let opts = TriangulateOptions { method, max_ray_gap_mm: args.max_ray_gap_mm, z_range_mm };
    let points = triangulate::triangulate(&corr, &rig, &opts)
        .with_context(|| format!("{} with the rig {}", args.decoded.display(), args.rig.display()))?;
    let mut cloud = triangulate::point_cloud(&points, &corr);
    if cloud.is_empty() {
        let valid = corr.valid_count();
        if valid == 0 {
            bail!("{}: no valid pixel in status.png, so no point to triangulate", args.decoded.display());
        }
        bail!(
            "{}: none of the {valid} valid pixels triangulated with the rig {}: check the rig (baseline, projector size{}) and --z-range-mm",
            args.decoded.display(),
            args.rig.display(),
            if args.projector_size.is_some() { ", --projector-size" } else { "" }
        );
    }
    let mut mesh =
        triangulate::grid_mesh(&points, &corr, &rig.camera, &MeshOptions { max_edge_ratio: args.max_edge_ratio });
    // A colour capture's texture colours the points; the mesh's vertices are the cloud's, in order.
    if let Some(rgb) = read_texture_rgb(&args.decoded)? {
        if cloud.set_colour(&rgb) {
            mesh.colour.clone_from(&cloud.colour);
        }
    }
    let format = if args.ascii { PlyFormat::Ascii } else { PlyFormat::BinaryLittleEndian };
    write_cloud_ply(&out.join("cloud.ply"), &cloud, format)?;
    write_mesh_ply(&out.join("mesh.ply"), &mesh, format)?;
    if args.obj {
        lumetric::io::obj::write_mesh_obj(&out.join("mesh.obj"), &mesh)?;
    }
    let depth = depth_image(&points);
    lumetric::io::write_tiff_f32(&out.join("depth.tiff"), &depth)?;
    let preview = PreviewOptions { unit: "mm".into(), title: Some("depth z".into()), ..PreviewOptions::default() };
    write_preview(&out.join("depth.png"), &depth, &preview)?;
    let z: Vec<f32> = depth.as_slice().iter().copied().filter(|v| v.is_finite()).collect();
    let (zmin, zmax) = z.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    let summary = json!({
        "decoded": args.decoded.display().to_string(),
        "rig": args.rig.display().to_string(),
        "valid_pixels": corr.valid_count(),
        "points": cloud.len(),
        "triangles": mesh.faces.len(),
        "z_min_mm": zmin, "z_max_mm": zmax,
        "baseline_mm": rig.baseline_mm(),
        "elapsed_s": t0.elapsed().as_secs_f64(),
    });
    write_json(&out.join("reconstruct.json"), &summary)?;
    let out = out.commit("reconstruct")?;
    println!(
        "{} points, {} triangles, depth {zmin:.1}..{zmax:.1} mm; cloud.ply, mesh.ply, depth.png in {}",
        cloud.len(),
        mesh.faces.len(),
        out.display()
    );
    Ok(())
}
