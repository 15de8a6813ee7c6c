//! The elemental-set manifest: a TOML file naming the images, the camera
//! positions and the optics.
//!
//! ```toml
//! focal_mm = 120.0
//! pixel_pitch_um = 15.0
//! reference = "img_04.png"        # or an index into the views
//!
//! # either explicit views ...
//! [[view]]
//! image = "img_00.png"
//! x_m = 0.0
//! y_m = 0.0                       # optional, default 0 (a horizontal rail)
//! dx_px = 0.0                     # optional fine correction, px
//! dy_px = 0.0
//!
//! # ... or a grid shorthand: view (x, y) at (x·pitch, y·pitch) metres
//! [grid]
//! pitch_m = 0.002
//! pattern = "{x}_{y}.png"
//! cols = 5
//! rows = 5
//! ```
//!
//! Image paths are relative to the manifest's folder. Images are read as grey
//! `f32` in `[0, 1]` (8-bit divided by 255, 16-bit by 65535; colour converted
//! with Rec.601 luma). Positions follow the module conventions (metres in the
//! reference camera's frame, x right, y down). Without `reference` the view
//! nearest the centroid of the positions is the reference (the first on ties).

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{ElementalSet, IntegralError, View};
use crate::frames::Frame;
use crate::image::Image;
use crate::io::image_io::{read_frame_with, ColorPolicy};

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    focal_mm: Option<f64>,
    pixel_pitch_um: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reference: Option<Reference>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    view: Vec<ViewEntry>,
    #[serde(skip_serializing_if = "Option::is_none")]
    grid: Option<Grid>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(untagged)]
enum Reference {
    Index(usize),
    Image(String),
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct ViewEntry {
    image: Option<String>,
    x_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    y_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dx_px: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dy_px: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Grid {
    pitch_m: f64,
    pattern: String,
    cols: usize,
    rows: usize,
}

fn err(path: &Path, why: impl Into<String>) -> IntegralError {
    IntegralError::Manifest { path: path.display().to_string(), why: why.into() }
}

/// Reads an image as grey `f32` in `[0, 1]` (8-bit / 255, 16-bit / 65535,
/// colour through Rec.601 luma).
///
/// # Errors
/// The file cannot be read or decoded ([`IntegralError::Manifest`] naming it).
pub fn read_grey_unit(path: &Path) -> Result<Image<f32>, IntegralError> {
    let frame = read_frame_with(path, ColorPolicy::ToGrey).map_err(|e| {
        // The reader's message already starts with the path: do not say it twice.
        let text = e.to_string();
        let prefix = format!("{}: ", path.display());
        err(path, text.strip_prefix(&prefix).unwrap_or(&text).to_string())
    })?;
    Ok(match frame {
        Frame::U8(i) => i.map(|&v| f32::from(v) / 255.0),
        Frame::U16(i) => i.map(|&v| f32::from(v) / 65535.0),
    })
}

/// Reads every image in parallel (see [`read_grey_unit`]).
pub(crate) fn read_all(paths: &[PathBuf]) -> Result<Vec<Image<f32>>, IntegralError> {
    paths.par_iter().map(|p| read_grey_unit(p)).collect()
}

/// Loads a manifest and its images into an [`ElementalSet`].
///
/// # Errors
/// See [`load_with_paths`].
pub fn load(path: &Path) -> Result<ElementalSet, IntegralError> {
    load_with_paths(path).map(|(s, _)| s)
}

/// Loads a manifest and its images; also returns the image paths (resolved
/// against the manifest's folder), in the views' order.
///
/// # Errors
/// [`IntegralError::Manifest`] naming the field: unreadable or malformed TOML,
/// an unknown key, a missing `focal_mm` or `pixel_pitch_um`, a view without
/// `image` or `x_m`, no views, both or neither of `[[view]]` and `[grid]`, an
/// unknown reference, an unreadable image or images of different sizes (the
/// message names the image file).
pub fn load_with_paths(path: &Path) -> Result<(ElementalSet, Vec<PathBuf>), IntegralError> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let m: ManifestFile = toml::from_str(&text).map_err(|e| err(path, e.to_string().trim_end().to_string()))?;
    let focal_mm = m.focal_mm.ok_or_else(|| err(path, "focal_mm is missing (the focal length, mm)"))?;
    let pitch_um =
        m.pixel_pitch_um.ok_or_else(|| err(path, "pixel_pitch_um is missing (the sensor's pixel pitch, µm)"))?;
    let (names, views) = match (&m.grid, m.view.is_empty()) {
        (Some(_), false) => return Err(err(path, "both [[view]] and [grid] are given, expected one of them")),
        (None, true) => return Err(err(path, "no views: expected [[view]] entries or a [grid] table")),
        (Some(g), true) => grid_views(path, g)?,
        (None, false) => explicit_views(path, &m.view)?,
    };
    let reference = match &m.reference {
        None => centroid_view(&views),
        Some(Reference::Index(i)) if *i < views.len() => *i,
        Some(Reference::Index(i)) => {
            return Err(err(path, format!("reference is {i}, expected an index below the {} views", views.len())))
        }
        Some(Reference::Image(name)) => names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| err(path, format!("reference '{name}' is none of the views' images")))?,
    };
    let dir = path.parent().unwrap_or_else(|| Path::new(""));
    let paths: Vec<PathBuf> = names.iter().map(|n| dir.join(n)).collect();
    let images = read_all(&paths)?;
    let set = ElementalSet::new(images, views, focal_mm * 1e-3, pitch_um * 1e-6, reference)
        .map_err(|e| err(path, e.to_string()))?;
    Ok((set, paths))
}

fn explicit_views(path: &Path, entries: &[ViewEntry]) -> Result<(Vec<String>, Vec<View>), IntegralError> {
    let mut names = Vec::with_capacity(entries.len());
    let mut views = Vec::with_capacity(entries.len());
    for (i, v) in entries.iter().enumerate() {
        let image = v.image.clone().ok_or_else(|| err(path, format!("view {i} has no image")))?;
        let x = v.x_m.ok_or_else(|| err(path, format!("view {i} ({image}) has no x_m (its position, metres)")))?;
        views.push(View {
            name: image.clone(),
            position_m: [x, v.y_m.unwrap_or(0.0)],
            correction_px: [v.dx_px.unwrap_or(0.0), v.dy_px.unwrap_or(0.0)],
        });
        names.push(image);
    }
    Ok((names, views))
}

fn grid_views(path: &Path, g: &Grid) -> Result<(Vec<String>, Vec<View>), IntegralError> {
    if g.cols == 0 || g.rows == 0 {
        return Err(err(path, format!("grid is {}x{}, expected at least one column and row", g.cols, g.rows)));
    }
    if !(g.pitch_m.is_finite() && g.pitch_m > 0.0) {
        return Err(err(path, format!("grid.pitch_m is {}, expected a positive number of metres", g.pitch_m)));
    }
    if !g.pattern.contains("{x}") && !g.pattern.contains("{y}") {
        return Err(err(path, format!("grid.pattern '{}' has neither {{x}} nor {{y}}", g.pattern)));
    }
    let mut names = Vec::new();
    let mut views = Vec::new();
    for y in 0..g.rows {
        for x in 0..g.cols {
            let name = g.pattern.replace("{x}", &x.to_string()).replace("{y}", &y.to_string());
            views.push(View {
                name: name.clone(),
                position_m: [x as f64 * g.pitch_m, y as f64 * g.pitch_m],
                correction_px: [0.0; 2],
            });
            names.push(name);
        }
    }
    Ok((names, views))
}

fn centroid_view(views: &[View]) -> usize {
    let n = views.len() as f64;
    let cx = views.iter().map(|v| v.position_m[0]).sum::<f64>() / n;
    let cy = views.iter().map(|v| v.position_m[1]).sum::<f64>() / n;
    let mut best = (0, f64::INFINITY);
    for (i, v) in views.iter().enumerate() {
        let d = (v.position_m[0] - cx).hypot(v.position_m[1] - cy);
        if d < best.1 - 1e-12 {
            best = (i, d);
        }
    }
    best.0
}

/// Writes a manifest for `set` with explicit views (atomically); `image_names`
/// are the images' paths as the manifest should state them (relative to the
/// manifest's folder), one per view. The images themselves are not written.
///
/// # Errors
/// A name list of the wrong length, or the file cannot be written.
pub fn save(set: &ElementalSet, image_names: &[String], path: &Path) -> Result<(), IntegralError> {
    if image_names.len() != set.len() {
        return Err(err(
            path,
            format!("{} image names for {} views, expected one per view", image_names.len(), set.len()),
        ));
    }
    let view = set
        .views()
        .iter()
        .zip(image_names)
        .map(|(v, n)| ViewEntry {
            image: Some(n.clone()),
            x_m: Some(v.position_m[0]),
            y_m: Some(v.position_m[1]),
            dx_px: Some(v.correction_px[0]),
            dy_px: Some(v.correction_px[1]),
        })
        .collect();
    let m = ManifestFile {
        focal_mm: Some(set.focal_m() * 1e3),
        pixel_pitch_um: Some(set.pixel_pitch_m() * 1e6),
        reference: Some(Reference::Index(set.reference())),
        view,
        grid: None,
    };
    let text = toml::to_string(&m).map_err(|e| err(path, format!("cannot encode: {e}")))?;
    crate::io::write_atomic(path, |w| {
        use std::io::Write;
        w.write_all(text.as_bytes())
    })
    .map_err(|e| err(path, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::image_io::{write_png_u16, write_png_u8};

    fn write_images(dir: &Path, names: &[&str], w: usize, h: usize) {
        for (k, n) in names.iter().enumerate() {
            let img = Image::from_fn(w, h, |x, y| ((x * 7 + y * 3 + k * 11) % 256) as u8);
            write_png_u8(&dir.join(n), &img).unwrap();
        }
    }

    #[test]
    fn explicit_views_load_with_positions_corrections_and_reference() {
        let dir = tempfile::tempdir().unwrap();
        write_images(dir.path(), &["a.png", "b.png", "c.png"], 8, 6);
        let text = r#"
focal_mm = 120.0
pixel_pitch_um = 15.0
reference = "b.png"
[[view]]
image = "a.png"
x_m = -0.5
[[view]]
image = "b.png"
x_m = 0.0
y_m = 0.25
[[view]]
image = "c.png"
x_m = 0.5
dx_px = 1.5
dy_px = -0.5
"#;
        let p = dir.path().join("set.toml");
        std::fs::write(&p, text).unwrap();
        let (set, paths) = load_with_paths(&p).unwrap();
        assert_eq!(set.len(), 3);
        assert_eq!(set.reference(), 1);
        assert!((set.focal_m() - 0.12).abs() < 1e-12 && (set.pixel_pitch_m() - 15e-6).abs() < 1e-15);
        assert_eq!(set.views()[1].position_m, [0.0, 0.25]);
        assert_eq!(set.views()[2].correction_px, [1.5, -0.5]);
        assert_eq!(paths[2], dir.path().join("c.png"));
        // 8-bit scaled to [0, 1].
        let v = set.images()[0].get(1, 0).unwrap();
        assert!((v - 7.0 / 255.0).abs() < 1e-6, "{v}");
    }

    #[test]
    fn a_grid_and_16_bit_images() {
        let dir = tempfile::tempdir().unwrap();
        for y in 0..2 {
            for x in 0..3 {
                let img = Image::from_fn(4, 4, |_, _| 65535u16);
                write_png_u16(&dir.path().join(format!("{x}_{y}.png")), &img).unwrap();
            }
        }
        let p = dir.path().join("grid.toml");
        std::fs::write(&p, "focal_mm = 35\npixel_pitch_um = 56.25\n[grid]\npitch_m = 0.002\npattern = \"{x}_{y}.png\"\ncols = 3\nrows = 2\n").unwrap();
        let set = load(&p).unwrap();
        assert_eq!(set.len(), 6);
        assert_eq!(set.views()[5].name, "2_1.png");
        assert!((set.views()[5].position_m[0] - 0.004).abs() < 1e-12);
        assert!((set.views()[5].position_m[1] - 0.002).abs() < 1e-12);
        // Centroid (0.002, 0.001): views (1,0) and (1,1) tie, the first wins.
        assert_eq!(set.reference(), 1);
        assert!((set.images()[3].get(2, 2).unwrap() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn save_then_load_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        write_images(dir.path(), &["p.png", "q.png"], 5, 5);
        let p = dir.path().join("m.toml");
        std::fs::write(&p, "focal_mm = 50\npixel_pitch_um = 4\nreference = 1\n[[view]]\nimage = \"p.png\"\nx_m = 0.1\ny_m = -0.2\ndx_px = 0.3\n[[view]]\nimage = \"q.png\"\nx_m = 0.4\n").unwrap();
        let a = load(&p).unwrap();
        let out = dir.path().join("saved.toml");
        save(&a, &["p.png".into(), "q.png".into()], &out).unwrap();
        let b = load(&out).unwrap();
        assert_eq!(a.views(), b.views());
        assert_eq!(b.reference(), 1);
        assert!((a.focal_m() - b.focal_m()).abs() < 1e-15);
        assert!((a.pixel_pitch_m() - b.pixel_pitch_m()).abs() < 1e-18);
        assert!(save(&a, &["p.png".into()], &out).is_err());
    }

    fn load_err(dir: &Path, text: &str) -> String {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        load(&p).unwrap_err().to_string()
    }

    #[test]
    fn bad_manifests_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        write_images(dir.path(), &["a.png", "b.png"], 8, 6);
        write_images(dir.path(), &["big.png"], 9, 6);
        let d = dir.path();
        let view_a = "[[view]]\nimage = \"a.png\"\nx_m = 0.0\n";
        let e = load_err(d, &format!("pixel_pitch_um = 5\n{view_a}"));
        assert!(e.contains("focal_mm") && e.contains("bad.toml"), "{e}");
        let e = load_err(d, &format!("focal_mm = 5\n{view_a}"));
        assert!(e.contains("pixel_pitch_um"), "{e}");
        let e = load_err(d, "focal_mm = 5\npixel_pitch_um = 5\n[[view]]\nimage = \"a.png\"\n");
        assert!(e.contains("x_m") && e.contains("a.png"), "{e}");
        let e = load_err(d, "focal_mm = 5\npixel_pitch_um = 5\n");
        assert!(e.contains("no views"), "{e}");
        let e = load_err(d, &format!("focal_mm = 5\npixel_pitch_um = 5\nfocus = 3\n{view_a}"));
        assert!(e.contains("focus"), "{e}");
        let e =
            load_err(d, &format!("focal_mm = 5\npixel_pitch_um = 5\n{view_a}[[view]]\nimage = \"big.png\"\nx_m = 1\n"));
        assert!(e.contains("big.png") && e.contains("9x6"), "{e}");
        let e = load_err(d, &format!("focal_mm = 5\npixel_pitch_um = 5\nreference = \"z.png\"\n{view_a}"));
        assert!(e.contains("z.png"), "{e}");
        let e = load_err(
            d,
            &format!("focal_mm = 5\npixel_pitch_um = 5\n{view_a}[[view]]\nimage = \"gone.png\"\nx_m = 1\n"),
        );
        assert!(e.contains("gone.png"), "{e}");
        let e = load_err(d, &format!("focal_mm = -5\npixel_pitch_um = 5\n{view_a}"));
        assert!(e.contains("focal"), "{e}");
    }
}
