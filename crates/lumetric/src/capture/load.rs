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
    Ok(Capture { dir: dir.to_path_buf(), manifest, kinds, files, frames, colour })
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
