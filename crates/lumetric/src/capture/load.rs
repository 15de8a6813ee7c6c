//! Loading a capture from a folder: the manifest (or a [`Layout`]) and its frames.

use std::path::{Path, PathBuf};

use super::manifest::{Layout, Manifest, ManifestError};
use crate::codec::FrameKind;
use crate::frames::FrameStack;
use crate::io::image_io::{read_frames, ColorPolicy};
use crate::io::IoError;

/// The manifest file name inside a capture folder.
pub const MANIFEST_FILE: &str = "capture.toml";

/// Why a capture folder cannot be loaded. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The folder does not exist or is not a folder.
    #[error("{0}: not a folder")]
    NotADir(PathBuf),
    /// No manifest and no layout given.
    #[error(
        "{0}: no capture.toml, expected one beside the frames (or pass a layout such as --layout opencv-graycode)"
    )]
    NoManifest(PathBuf),
    /// A layout was given but the folder holds no image.
    #[error("{0}: no image files, expected .png, .bmp or .tif frames")]
    Empty(PathBuf),
    /// The manifest is invalid.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// A frame the manifest lists is not there.
    #[error("{path}: missing, {manifest} lists it as the {what} frame")]
    MissingFrame {
        /// The missing file.
        path: PathBuf,
        /// The manifest (or layout) that lists it.
        manifest: String,
        /// What the frame is.
        what: String,
    },
    /// The frames disagree with the camera size in the manifest.
    #[error("{path} is {got_w}x{got_h}, capture.toml [camera] size is {want_w}x{want_h}")]
    CameraSize {
        /// The first frame.
        path: PathBuf,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The manifest's width.
        want_w: u32,
        /// The manifest's height.
        want_h: u32,
    },
    /// Reading a file failed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// The exposures of a bracketed capture cannot be fused.
    #[error("{manifest}: {source}")]
    Fusion {
        /// The manifest.
        manifest: String,
        /// Why.
        source: crate::photometry::fusion::FusionError,
    },
}

/// What a bracketed capture (`[hdr]` in capture.toml) held before it was fused.
#[derive(Debug, Clone, PartialEq)]
pub struct Bracket {
    /// The relative exposures.
    pub exposures: Vec<f64>,
    /// Frames read: frames per exposure × exposures.
    pub frames_in: usize,
    /// Frames per exposure (the codec's frames).
    pub frames_per_exposure: usize,
    /// Fused units per grey level of the longest exposure (≤ 1): decoding
    /// thresholds in grey levels are multiplied by it.
    pub units_per_dn: f64,
    /// Fused units per grey level at relative exposure 1.
    pub scale: f64,
    /// Per pixel, fused units per grey level of the noise of the samples kept
    /// ([`crate::photometry::fusion::Fused::dn_scale`]).
    pub dn_scale: crate::image::Image<f32>,
}

/// A loaded capture.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The folder.
    pub dir: PathBuf,
    /// The manifest (read, or made from the layout).
    pub manifest: Manifest,
    /// What each frame is.
    pub kinds: Vec<FrameKind>,
    /// The frames' files, in capture order.
    pub files: Vec<PathBuf>,
    /// The frames (grey: colour files are converted by Rec.601 luma, see
    /// [`crate::io::image_io`]).
    pub frames: FrameStack,
    /// For a colour capture, the colour of its white frame (8-bit RGB, as stored):
    /// the texture of the scene in colour. `None` when the frames are grey or the
    /// capture has no white frame.
    pub colour: Option<crate::io::RgbImage>,
    /// For a bracketed capture: `frames` are the fused frames (U16, one per
    /// codec frame, `kinds` the kinds of one exposure) and this says what went in.
    pub bracket: Option<Bracket>,
}

/// True for file names lumetric reads as frames.
#[must_use]
pub fn is_image_file(p: &Path) -> bool {
    matches!(
        p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref(),
        Some("png" | "bmp" | "tif" | "tiff" | "jpg" | "jpeg")
    )
}

/// Orders names with their digit runs compared as numbers: `2.bmp` before `10.bmp`.
#[must_use]
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for ((da, sa), (db, sb)) in ca.iter().zip(&cb) {
        let ord = if *da && *db {
            let (ta, tb) = (sa.trim_start_matches('0'), sb.trim_start_matches('0'));
            ta.len().cmp(&tb.len()).then(ta.cmp(tb)).then(sa.len().cmp(&sb.len()))
        } else {
            sa.cmp(sb)
        };
        if ord.is_ne() {
            return ord;
        }
    }
    ca.len().cmp(&cb.len())
}

/// Image files of a folder in natural order.
pub fn list_images(dir: &Path) -> Result<Vec<String>, CaptureError> {
    let rd = std::fs::read_dir(dir).map_err(|_| CaptureError::NotADir(dir.to_path_buf()))?;
    let mut names: Vec<String> = rd
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_image_file(Path::new(n)))
        .collect();
    names.sort_by(|a, b| natural_cmp(a, b));
    Ok(names)
}

/// Loads a capture folder: `capture.toml` when there, else the `layout` over the
/// folder's images in natural order. With both, the layout wins (the manifest
/// may describe the patterns of another set).
///
/// Frames listed outside the folder (absolute paths, `..` above it, or symlinks
/// that lead out of it) are refused; [`load_capture_with`] can allow them.
pub fn load_capture(dir: &Path, layout: Option<Layout>, policy: ColorPolicy) -> Result<Capture, CaptureError> {
    load_capture_with(dir, layout, policy, false)
}

/// As [`load_capture`]; `allow_outside_paths` accepts frames the manifest lists outside its folder.
pub fn load_capture_with(
    dir: &Path,
    layout: Option<Layout>,
    policy: ColorPolicy,
    allow_outside_paths: bool,
) -> Result<Capture, CaptureError> {
    if !dir.is_dir() {
        return Err(CaptureError::NotADir(dir.to_path_buf()));
    }
    let manifest_path = dir.join(MANIFEST_FILE);
    let (manifest, source) = match layout {
        Some(layout) => {
            let names = list_images(dir)?;
            if names.is_empty() {
                return Err(CaptureError::Empty(dir.to_path_buf()));
            }
            let m = layout.manifest(&names).map_err(|e| match e {
                ManifestError::Field { field, why } => {
                    ManifestError::Field { field: format!("{}: {field}", dir.display()), why }
                }
                other => other,
            })?;
            (m, "the layout".to_string())
        }
        None => {
            if !manifest_path.is_file() {
                return Err(if list_images(dir)?.is_empty() {
                    CaptureError::Empty(dir.to_path_buf())
                } else {
                    CaptureError::NoManifest(dir.to_path_buf())
                });
            }
            let text = crate::limits::read_text(&manifest_path).map_err(|e| ManifestError::Toml(e.to_string()))?;
            let name = manifest_path.display().to_string();
            (Manifest::parse_with(&text, &name, allow_outside_paths)?, name)
        }
    };
    let kinds = manifest.kinds()?;
    let files: Vec<PathBuf> = manifest.frames.iter().map(|f| dir.join(&f.file)).collect();
    let real_dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    for (path, kind) in files.iter().zip(&kinds) {
        if !path.is_file() {
            return Err(CaptureError::MissingFrame { path: path.clone(), manifest: source, what: kind.describe() });
        }
        let real = path.canonicalize().unwrap_or_else(|_| path.clone());
        if !allow_outside_paths && !real.starts_with(&real_dir) {
            return Err(CaptureError::Manifest(ManifestError::Field {
                field: format!("{source}: the {} frame {}", kind.describe(), path.display()),
                why: format!(
                    "leads to {} outside the capture folder (a symlink?); pass --allow-outside-paths to allow it",
                    real.display()
                ),
            }));
        }
    }
    let frames = read_frames(&files, policy)?;
    if let Some(cam) = &manifest.camera {
        let (w, h) = frames.size();
        if (w, h) != (cam.size[0] as usize, cam.size[1] as usize) {
            return Err(CaptureError::CameraSize {
                path: files[0].clone(),
                got_w: w,
                got_h: h,
                want_w: cam.size[0],
                want_h: cam.size[1],
            });
        }
    }
    // The white frame's colour, when it has any (the frames themselves are grey by now).
    let colour = match kinds.iter().position(|k| *k == FrameKind::White) {
        Some(i) if policy == ColorPolicy::ToGrey => crate::io::read_colour(&files[i])?,
        _ => None,
    };
    let (frames, kinds, bracket) = match manifest.bracket()? {
        None => (frames, kinds, None),
        Some(groups) => fuse_bracket(frames, &kinds, &groups, &manifest, &source)?,
    };
    Ok(Capture { dir: dir.to_path_buf(), manifest, kinds, files, frames, colour, bracket })
}

/// Fuses the exposures of a bracketed capture (groups of frame indices per exposure).
fn fuse_bracket(
    frames: FrameStack,
    kinds: &[FrameKind],
    groups: &[Vec<usize>],
    manifest: &Manifest,
    source: &str,
) -> Result<(FrameStack, Vec<FrameKind>, Option<Bracket>), CaptureError> {
    use crate::photometry::fusion::{fuse, FusionOptions};
    let hdr = manifest.hdr.clone().unwrap_or(super::manifest::HdrSection {
        exposures: Vec::new(),
        saturation: None,
        noise_floor: None,
    });
    // The frames move into their exposure's set (each index is in one group).
    fn split<T>(v: Vec<T>, groups: &[Vec<usize>], wrap: fn(Vec<T>) -> FrameStack) -> Vec<FrameStack> {
        let mut slots: Vec<Option<T>> = v.into_iter().map(Some).collect();
        groups
            .iter()
            .map(|g| wrap(g.iter().filter_map(|&i| slots.get_mut(i).and_then(Option::take)).collect()))
            .collect()
    }
    let brackets = match frames {
        FrameStack::U8(v) => split(v, groups, FrameStack::U8),
        FrameStack::U16(v) => split(v, groups, FrameStack::U16),
    };
    let opts = FusionOptions { saturation: hdr.saturation, noise_floor: hdr.noise_floor, response: None };
    let fused = fuse(&brackets, &hdr.exposures, &opts)
        .map_err(|e| CaptureError::Fusion { manifest: source.to_string(), source: e })?;
    let one: Vec<FrameKind> =
        groups.first().map(|g| g.iter().filter_map(|&i| kinds.get(i).copied()).collect()).unwrap_or_default();
    let bracket = Bracket {
        exposures: fused.exposures.clone(),
        frames_in: fused.frames_in,
        frames_per_exposure: fused.frames_per_exposure,
        units_per_dn: fused.units_per_dn(),
        scale: fused.scale,
        dn_scale: fused.dn_scale,
    };
    Ok((fused.frames, one, Some(bracket)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_numbers() {
        let mut v = vec!["10.bmp", "2.bmp", "1.bmp", "graycode_03.png", "graycode_12.png", "a.png"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["1.bmp", "2.bmp", "10.bmp", "a.png", "graycode_03.png", "graycode_12.png"]);
    }
}
