//! `lumetric calibrate rig` and `lumetric calibrate camera`: chessboard or ChArUco views →
//! calibrated camera (and projector through the Gray code) → rig files, report,
//! per-view pictures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use lumetric::calib::camera::{calibrate_camera, BoardView, CameraCalibOptions, CameraCalibration};
use lumetric::calib::charuco::{ArucoDictionary, CharucoSpec};
use lumetric::calib::chessboard::BoardCorners;
use lumetric::calib::procam::{
    board_plane_fit, calibrate_procam_with, Board, ProCamCalibration, ProCamError, ProCamView, MIN_VIEWS,
};
use lumetric::calib::projector::ProjectorCornerOptions;
use lumetric::calib::stereo::{to_rig, StereoCalibration, StereoOptions};
use lumetric::capture::load::load_capture;
use lumetric::codec::{Codec, FrameKind};
use lumetric::frames::Frame;
use lumetric::geom::camera::{CameraModel, Pose};
use lumetric::geom::opencv::{FileStorage, FsMatrix, FsNode};
use lumetric::geom::rig::{OpenCvKeys, Rig, RigMetadata};
use lumetric::io::ColorPolicy;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde_json::json;

use crate::decode::{layout_from_args, LayoutArg};
use crate::outdir::OutDir;
use crate::util::{parse_size, positive, write_json};

/// What `--board` names: a chessboard's inner corners, or a ChArUco board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardKind {
    /// A chessboard of `(cols, rows)` inner corners.
    Chessboard((usize, usize)),
    /// A ChArUco board, described by `--squares`, `--marker` and `--dictionary`.
    Charuco,
}

/// Parses `COLSxROWS` inner corners (e.g. `9x7`) or `charuco`.
fn parse_board(s: &str) -> Result<BoardKind, String> {
    if s.trim().eq_ignore_ascii_case("charuco") {
        return Ok(BoardKind::Charuco);
    }
    let (w, h) = parse_size(s).map_err(|e| format!("{e} (inner corners COLSxROWS, e.g. 9x7, or charuco)"))?;
    if w < 2 || h < 2 {
        return Err(format!("\"{s}\": a board needs at least 2x2 inner corners"));
    }
    Ok(BoardKind::Chessboard((w as usize, h as usize)))
}

/// Parses ChArUco `COLSxROWS` squares (e.g. `7x5`).
fn parse_squares(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = parse_size(s).map_err(|e| format!("{e} (ChArUco squares COLSxROWS, e.g. 7x5)"))?;
    if w < 2 || h < 2 {
        return Err(format!("\"{s}\": a ChArUco board needs at least 2x2 squares (squares, not inner corners)"));
    }
    Ok((w as usize, h as usize))
}

/// The flags that describe the board, shared by every calibration that finds one.
#[derive(Debug, Clone, Args)]
pub struct BoardFlags {
    /// The board: a chessboard's inner corners COLSxROWS (OpenCV's patternSize), e.g. 9x7, or
    /// `charuco` for a ChArUco board (then --squares, --marker and --dictionary describe it).
    #[arg(long, value_parser = parse_board)]
    pub board: BoardKind,
    /// Side of one chessboard square, mm (any unit works: all lengths come out in it).
    #[arg(long)]
    pub square: f64,
    /// ChArUco board: squares COLSxROWS (OpenCV's squaresX x squaresY; squares, not inner corners), e.g. 7x5.
    #[arg(long, value_parser = parse_squares)]
    pub squares: Option<(usize, usize)>,
    /// ChArUco board: side of one marker, black border included, in the unit of --square (smaller than it).
    #[arg(long)]
    pub marker: Option<f64>,
    /// ChArUco board: the markers' dictionary, by OpenCV's name, e.g. DICT_5X5_100 (boards in OpenCV's
    /// layout since 4.6; legacy-pattern boards are not read).
    #[arg(long)]
    pub dictionary: Option<String>,
    /// Accept boards seen in part (running off the image), with at least MIN_CORNERS
    /// corners (`--partial` alone: 12; `--partial=N`: N): put boards into the image's corners and edges,
    /// where the distortion is largest, without keeping the whole board in view. A ChArUco board is
    /// always accepted in part (at least 6 corners unless --partial=N says otherwise).
    #[arg(long, value_name = "MIN_CORNERS", num_args = 0..=1, require_equals = true, default_missing_value = "12")]
    pub partial: Option<usize>,
}

impl BoardFlags {
    /// The library's board, every flag checked (call before creating the output folder).
    ///
    /// # Errors
    /// A flag out of range or missing, named as the user typed it.
    pub fn board(&self) -> Result<Board> {
        let square = self.square;
        if !(square.is_finite() && square > 0.0) {
            bail!("--square {square}: expected the positive side of one square, mm");
        }
        let inner = match self.board {
            BoardKind::Chessboard(inner) => inner,
            BoardKind::Charuco => return self.charuco(),
        };
        let given: Vec<&str> = [
            self.squares.map(|_| "--squares"),
            self.marker.map(|_| "--marker"),
            self.dictionary.as_ref().map(|_| "--dictionary"),
        ]
        .into_iter()
        .flatten()
        .collect();
        if !given.is_empty() {
            bail!(
                "{} describe a ChArUco board, and --board {}x{} is a chessboard: pass --board charuco, or leave them out",
                given.join(", "),
                inner.0,
                inner.1
            );
        }
        Ok(Board { inner, square_mm: square, partial: self.partial, charuco: None })
    }

    fn charuco(&self) -> Result<Board> {
        let square = self.square;
        let squares = self.squares.context("--board charuco needs --squares COLSxROWS (squares, e.g. 7x5)")?;
        let marker = self.marker.context("--board charuco needs --marker, the side of one marker in mm")?;
        let name = self.dictionary.as_deref().context("--board charuco needs --dictionary, e.g. DICT_5X5_100")?;
        let marker = positive("--marker", marker)?;
        if marker >= square {
            bail!("--marker {marker} must be smaller than --square {square} (the marker sits inside a light square)");
        }
        let dictionary = ArucoDictionary::from_name(name).map_err(|e| anyhow::anyhow!("--dictionary: {e}"))?;
        let spec = CharucoSpec { squares, square_mm: square, marker_mm: marker, dictionary };
        if spec.marker_count() > dictionary.len() {
            bail!(
                "--squares {}x{} needs {} markers, --dictionary {} has {}: pick a larger dictionary",
                squares.0,
                squares.1,
                spec.marker_count(),
                dictionary.name(),
                dictionary.len()
            );
        }
        Ok(Board::charuco(CharucoSpec::new(squares, square, marker, dictionary)?, self.partial))
    }
}

/// The board as the reports and corners.json describe it.
pub fn board_json(board: &Board) -> serde_json::Value {
    let mut j = json!({"cols": board.inner.0, "rows": board.inner.1, "square_mm": board.square_mm});
    if let Some(c) = &board.charuco {
        j["kind"] = json!("charuco");
        j["squares"] = json!([c.squares.0, c.squares.1]);
        j["marker_mm"] = json!(c.marker_mm);
        j["dictionary"] = json!(c.dictionary.name());
    } else {
        j["kind"] = json!("chessboard");
    }
    j
}

/// Options shared by both calibrations.
#[derive(Debug, Args)]
pub struct BoardArgs {
    /// The board.
    #[command(flatten)]
    pub flags: BoardFlags,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Also refine the r⁶ distortion term k3 (held at 0 by default: a few views of a
    /// board that does not reach the image corners do not determine it).
    #[arg(long)]
    pub free_k3: bool,
    /// Convert colour images to grey instead of refusing them.
    #[arg(long)]
    pub grey: bool,
}

/// How the Gray-code capture folders of a board are read: `calibrate rig`'s
/// captures and `calibrate stereo --projector-captures`.
#[derive(Debug, Args)]
pub struct ProjectorCaptureArgs {
    /// Frame order of folders without a capture.toml.
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
    /// Projector size WxH (needed with --layout).
    #[arg(long = "projector-px", aliases = ["projector", "projector-size"], value_parser = parse_size)]
    pub projector: Option<(u32, u32)>,
    /// Half side of the window of decoded pixels around each corner for its local homography, px.
    #[arg(long = "window-px", alias = "window", default_value_t = 20)]
    pub window: usize,
}

impl ProjectorCaptureArgs {
    /// Refuses a zero window (a corner needs decoded pixels around it).
    pub fn check(&self) -> Result<()> {
        if self.window == 0 {
            bail!("{}: must be a positive number of pixels, got 0", crate::util::spelled("--window-px"));
        }
        Ok(())
    }

    /// The layout of folders without a capture.toml.
    pub fn layout(&self) -> Result<Option<lumetric::capture::Layout>> {
        layout_from_args(self.layout, self.projector)
    }

    /// The corner options of the projector's board corners.
    pub fn corner_options(&self) -> ProjectorCornerOptions {
        ProjectorCornerOptions { half_window_px: self.window, ..ProjectorCornerOptions::default() }
    }
}

/// Options of `lumetric calibrate rig`.
#[derive(Debug, Args)]
pub struct RigArgs {
    /// Capture folders, one per board pose (each with a capture.toml, or in --layout order).
    #[arg(required = true)]
    pub captures: Vec<PathBuf>,
    /// How the Gray-code capture folders are read.
    #[command(flatten)]
    pub capture: ProjectorCaptureArgs,
    /// Camera-only views: images of the same board (no Gray code, any light), or folders of
    /// them, e.g. the board in the camera image's corners and edges where the projector does not
    /// reach, so that the camera's distortion is measured over the whole image. They calibrate
    /// the camera only. Put this option after the capture folders.
    #[arg(long = "camera-views", value_name = "IMG_OR_DIR", num_args = 1..)]
    pub camera_views: Vec<PathBuf>,
    /// Shared options.
    #[command(flatten)]
    pub common: BoardArgs,
}

/// Options of `lumetric calibrate camera`.
#[derive(Debug, Args)]
pub struct CameraArgs {
    /// Images of the board, or folders of them (every image in a folder is one view).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Shared options.
    #[command(flatten)]
    pub common: BoardArgs,
}

/// One view of `calibrate rig`: its name, white frame path and the library's view.
struct RigView {
    white_path: PathBuf,
    view: ProCamView,
}

fn load_rig_view(dir: &Path, args: &RigArgs, layout: Option<lumetric::capture::manifest::Layout>) -> Result<RigView> {
    let policy = if args.common.grey { ColorPolicy::ToGrey } else { ColorPolicy::Strict };
    let capture = load_capture(dir, layout, policy)?;
    let white_index = capture
        .kinds
        .iter()
        .position(|k| *k == FrameKind::White)
        .with_context(|| format!("{}: the capture has no white frame to find the chessboard in", dir.display()))?;
    let white_path = capture.files[white_index].clone();
    let white = lumetric::io::read_frame_with(&white_path, policy)?;
    let codec = capture.manifest.codec()?;
    let corr = codec.decode(&capture.frames, &capture.kinds).with_context(|| format!("{}", dir.display()))?;
    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    Ok(RigView { white_path, view: ProCamView { name, white, corr } })
}

fn camera_opts(common: &BoardArgs) -> CameraCalibOptions {
    CameraCalibOptions { fix_k3: !common.free_k3, ..CameraCalibOptions::default() }
}

/// The image files of `paths`: files as given, folders as their images in name order.
fn image_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            for n in lumetric::capture::load::list_images(p)? {
                files.push(p.join(n));
            }
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// A view's name from its file: the file stem.
fn file_name(f: &Path) -> String {
    f.file_stem().map_or_else(|| f.display().to_string(), |s| s.to_string_lossy().into_owned())
}

/// Runs `lumetric calibrate rig`.
pub fn rig(args: &RigArgs) -> Result<()> {
    let t0 = Instant::now();
    let board = args.common.flags.board()?;
    args.capture.check()?;
    let inputs: Vec<&Path> = args.captures.iter().chain(&args.camera_views).map(PathBuf::as_path).collect();
    lumetric::limits::check_count(
        "calibrate rig (captures and --camera-views)",
        inputs.len(),
        lumetric::limits::Limit::Views,
    )?;
    let mut out = OutDir::new(&args.common.out, &inputs)?;
    let layout = args.capture.layout()?;
    let camera_files = image_files(&args.camera_views)?;
    lumetric::limits::check_count("--camera-views", camera_files.len(), lumetric::limits::Limit::Views)?;
    out.add_inputs(&camera_files)?;
    if !args.camera_views.is_empty() && camera_files.is_empty() {
        bail!(
            "--camera-views: no images in {}",
            args.camera_views.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let policy = if args.common.grey { ColorPolicy::ToGrey } else { ColorPolicy::Strict };
    let mut names: Vec<String> = camera_files.iter().map(|f| file_name(f)).collect();
    if (1..names.len()).any(|i| names[..i].contains(&names[i])) {
        // The same file name in several folders: prefix each with its folder.
        for (n, f) in names.iter_mut().zip(&camera_files) {
            if let Some(dir) = f.parent().and_then(Path::file_name) {
                *n = format!("{}_{n}", dir.to_string_lossy());
            }
        }
    }
    let camera_only: Vec<(String, Frame)> = camera_files
        .par_iter()
        .zip(names)
        .map(|(f, name)| Ok((name, lumetric::io::read_frame_with(f, policy)?)))
        .collect::<Result<_>>()?;
    if args.captures.len() < MIN_VIEWS {
        bail!("{} capture folders, expected at least {MIN_VIEWS} board poses at different tilts", args.captures.len());
    }
    let pb = crate::util::progress("decoding the board poses", args.captures.len() as u64);
    let loaded: Vec<RigView> = args
        .captures
        .par_iter()
        .map(|d| {
            let v = load_rig_view(d, args, layout);
            pb.inc(1);
            v
        })
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    let (white_paths, views): (Vec<PathBuf>, Vec<ProCamView>) =
        loaded.into_iter().map(|v| (v.white_path, v.view)).unzip();
    let (w, h) = views[0].white.size();
    let projector_size = views[0].corr.projector_size;
    let corner_opts = args.capture.corner_options();
    let opts = StereoOptions {
        camera: camera_opts(&args.common),
        projector: camera_opts(&args.common),
        ..StereoOptions::default()
    };
    let procam =
        calibrate_procam_with(&views, &camera_only, &board, projector_size, &corner_opts, &opts).map_err(|e| {
            let at = match &e {
                ProCamError::Chessboard { index, .. } | ProCamError::Size { index, .. } => Some(*index),
                _ => None,
            };
            let path = |i: usize| white_paths.get(i).or_else(|| camera_files.get(i - white_paths.len()));
            match at.and_then(path) {
                Some(p) => anyhow::Error::new(e).context(p.display().to_string()),
                None => anyhow::Error::new(e).context("calibrating the camera and projector"),
            }
        })?;
    let cal = &procam.calibration;
    let solve_s = t0.elapsed().as_secs_f64();
    let rig = to_rig(cal);
    rig.validate()?;

    // Each pose's board, triangulated with the new calibration, against its plane.
    let plane: Vec<serde_json::Value> = views
        .par_iter()
        .zip(&procam.corners)
        .map(|(v, c)| board_plane(v, c, &rig, board.inner, board.square_mm))
        .collect::<Result<_>>()?;

    write_rig_files(out.path(), &rig, cal)?;
    // Each view's object points, from its corners' grid labels (a part of a board has its own).
    let object: Vec<Vec<[f64; 2]>> =
        (0..procam.labels.len()).map(|i| procam.object_points(i, board.square_mm)).collect();
    for (i, v) in views.iter().enumerate() {
        let reproj_cam: Vec<Option<[f64; 2]>> =
            object[i].iter().map(|o| project(&cal.camera, &cal.camera_from_board[i], o)).collect();
        let path = out.join(format!("view_{i:02}_{}.png", v.name));
        draw_view(&path, &v.white, &procam.corners[i], origin_index(&procam.labels[i]), &reproj_cam, RIG_CAPTION)?;
    }
    for (k, (name, frame)) in camera_only.iter().enumerate() {
        let i = views.len() + k;
        let reproj_cam: Vec<Option<[f64; 2]>> =
            object[i].iter().map(|o| project(&cal.camera, &cal.camera_from_board[i], o)).collect();
        let path = out.join(format!("view_{i:02}_{name}.png"));
        draw_view(&path, frame, &procam.corners[i], origin_index(&procam.labels[i]), &reproj_cam, RIG_CAPTION)?;
    }
    let mut corners_json = json!({
        "board": board_json(&board),
        "camera_size": [w, h],
        "projector_size": [projector_size.0, projector_size.1],
        "fix_k3": !args.common.free_k3,
        "views": views.iter().enumerate().map(|(i, v)| json!({
            "name": v.name,
            "white_image": white_paths[i].canonicalize().unwrap_or_else(|_| white_paths[i].clone()),
            "object_mm": object[i],
            "camera_px": procam.corners[i],
            "projector_px": procam.projector_corners[i],
        })).collect::<Vec<_>>(),
    });
    if !camera_only.is_empty() {
        corners_json["camera_only_views"] = camera_files
            .iter()
            .enumerate()
            .map(|(k, f)| {
                json!({
                    "name": camera_only[k].0,
                    "image": f.canonicalize().unwrap_or_else(|_| f.clone()),
                    "object_mm": object[views.len() + k],
                    "camera_px": procam.corners[views.len() + k],
                })
            })
            .collect();
    }
    write_json(&out.join("corners.json"), &corners_json)?;
    let total_s = t0.elapsed().as_secs_f64();
    let names: Vec<String> = camera_only.iter().map(|(n, _)| n.clone()).collect();
    let report = rig_report(&views, &names, &procam, &rig, &plane, args, &board, solve_s, total_s);
    crate::util::write_summary(&out.join("report.json"), &report)?;
    let text = rig_paragraph(&report);
    lumetric::io::write_atomic(&out.join("report.txt"), |f| {
        std::io::Write::write_all(f, format!("{text}\n").as_bytes())
    })?;
    out.commit("calibrate rig")?;
    crate::say!("{text}");
    Ok(())
}

fn project(model: &CameraModel, pose: &Pose, o: &[f64; 2]) -> Option<[f64; 2]> {
    model.project(&pose.transform_point(&Vector3::new(o[0], o[1], 0.0))).map(|p| [p.x, p.y])
}

/// The view's board triangulated with the new calibration against its plane:
/// RMS distance, mm, in squares, and as a fraction of the board diagonal.
fn board_plane(
    v: &ProCamView,
    corners: &[[f64; 2]],
    rig: &Rig,
    board: (usize, usize),
    square: f64,
) -> Result<serde_json::Value> {
    let fit = board_plane_fit(&v.corr, rig, corners, board)?;
    let (cols, rows) = board;
    let diag = square * (((cols - 1) as f64).powi(2) + ((rows - 1) as f64).powi(2)).sqrt();
    Ok(match fit.rms_mm {
        Some(rms) => json!({
            "view": v.name, "points": fit.points.len(), "rms_mm": rms, "rms_squares": rms / square,
            "rms_fraction_of_board_diagonal": rms / diag,
        }),
        None => json!({"view": v.name, "points": fit.points.len(), "rms_mm": null}),
    })
}

fn write_rig_files(out: &Path, rig: &Rig, cal: &StereoCalibration) -> Result<()> {
    let meta = RigMetadata {
        rms_px: Some(cal.stereo_rms_px),
        comment: Some(format!(
            "lumetric calibrate rig: camera RMS {:.4} px, projector RMS {:.4} px, stereo RMS {:.4} px",
            cal.camera_rms_px, cal.projector_rms_px, cal.stereo_rms_px
        )),
        // --square is taken as mm (the rig's unit is that of --square).
        ..RigMetadata::default()
    };
    let toml = rig.to_toml_string_with(&meta);
    lumetric::io::write_atomic(&out.join("rig.toml"), |f| std::io::Write::write_all(f, toml.as_bytes()))?;
    let mut fs = rig.to_file_storage(&OpenCvKeys::stereo())?;
    fs.insert("cam_rms", FsNode::Real(cal.camera_rms_px));
    fs.insert("proj_rms", FsNode::Real(cal.projector_rms_px));
    fs.insert("stereo_rms", FsNode::Real(cal.stereo_rms_px));
    let yml = fs.to_yaml_string();
    let xml = fs.to_xml_string();
    lumetric::io::write_atomic(&out.join("rig.yml"), |f| std::io::Write::write_all(f, yml.as_bytes()))?;
    lumetric::io::write_atomic(&out.join("rig.xml"), |f| std::io::Write::write_all(f, xml.as_bytes()))?;
    Ok(())
}

fn intrinsics_json(c: &CameraModel) -> serde_json::Value {
    json!({
        "width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
        "distortion_k1_k2_p1_p2_k3": c.distortion.to_array(),
    })
}

/// The report; with camera-only views, the per-view lists keep to `views`
/// and the camera-only views get keys of their own (`outlier_views` indexes
/// `views_used` then `camera_only_views`).
#[allow(clippy::too_many_arguments)]
fn rig_report(
    views: &[ProCamView],
    camera_only: &[String],
    procam: &ProCamCalibration,
    rig: &Rig,
    plane: &[serde_json::Value],
    args: &RigArgs,
    board: &Board,
    solve_s: f64,
    total_s: f64,
) -> serde_json::Value {
    let cal = &procam.calibration;
    let p = &rig.projector_from_camera;
    let n = views.len();
    let mut report = json!({
        "views_used": views.iter().map(|v| v.name.clone()).collect::<Vec<_>>(),
        "corners_per_view": procam.corners[..n].iter().map(Vec::len).collect::<Vec<_>>(),
        "projector_corners_per_view": procam.projector_corners[..n].iter().map(|p| p.iter().flatten().count()).collect::<Vec<_>>(),
        "camera_rms_px": cal.camera_rms_px,
        "projector_rms_px": cal.projector_rms_px,
        "stereo_rms_px": cal.stereo_rms_px,
        "per_view_camera_rms_px": cal.per_view_camera_rms_px[..n],
        "per_view_projector_rms_px": cal.per_view_projector_rms_px[..n],
        "separate_camera_rms_px": cal.initial_camera.rms_px,
        "separate_projector_rms_px": cal.initial_projector.rms_px,
        "outlier_views": cal.outlier_views,
        "camera": intrinsics_json(&rig.camera),
        "projector": intrinsics_json(&rig.projector),
        "baseline_mm": rig.baseline_mm(),
        "rotation_deg": p.rotation_angle().to_degrees(),
        "projector_from_camera": {"rotation": p.rotation.transpose().as_slice(), "translation_mm": p.translation.as_slice()},
        "board": board_json(board),
        "fix_k3": !args.common.free_k3,
        "board_plane_rms": plane,
        "solve_s": solve_s,
        "elapsed_s": total_s,
    });
    if !camera_only.is_empty() {
        report["camera_only_views"] = json!(camera_only);
        report["camera_only_corners_per_view"] = json!(procam.corners[n..].iter().map(Vec::len).collect::<Vec<_>>());
        report["camera_only_per_view_camera_rms_px"] = json!(cal.per_view_camera_rms_px[n..]);
    }
    report
}

fn rig_paragraph(r: &serde_json::Value) -> String {
    let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    let planes: Vec<String> = r["board_plane_rms"]
        .as_array()
        .map(|a| a.iter().map(|p| format!("{:.3}", p["rms_mm"].as_f64().unwrap_or(f64::NAN))).collect())
        .unwrap_or_default();
    format!(
        "Calibrated camera and projector from {} views ({} corners each): camera RMS {:.3} px, projector RMS {:.3} px, \
         stereo RMS {:.3} px; camera fx {:.1} fy {:.1} px, projector fx {:.1} fy {:.1} px; baseline {:.2} mm, rotation {:.2}°. \
         Each board triangulated with this calibration lies within [{}] mm RMS of its plane.{} {:.2} s in all.",
        r["views_used"].as_array().map_or(0, Vec::len),
        r["corners_per_view"][0],
        f("camera_rms_px"),
        f("projector_rms_px"),
        f("stereo_rms_px"),
        r["camera"]["fx"].as_f64().unwrap_or(f64::NAN),
        r["camera"]["fy"].as_f64().unwrap_or(f64::NAN),
        r["projector"]["fx"].as_f64().unwrap_or(f64::NAN),
        r["projector"]["fy"].as_f64().unwrap_or(f64::NAN),
        f("baseline_mm"),
        f("rotation_deg"),
        planes.join(", "),
        r["camera_only_views"].as_array().map_or_else(String::new, |a| format!(
            " The camera also used {} camera-only views (board alone, no projector).",
            a.len()
        )),
        f("elapsed_s"),
    )
}

/// Draws the detected corners (green crosses) and the reprojected ones (red
/// squares) on the grey frame; corner 0, the board origin, is yellow.
/// The index of the labelled origin among a view's corners: label `[0, 0]`,
/// or for a part of a board the smallest label (row, then column).
pub(crate) fn origin_index(labels: &[[usize; 2]]) -> usize {
    (0..labels.len()).min_by_key(|&i| (labels[i][1], labels[i][0])).unwrap_or(0)
}

/// Draws the detected corners (green, the labelled origin `origin` yellow)
/// and the reprojected points (red boxes) over the frame.
pub(crate) fn draw_view(
    path: &Path,
    frame: &Frame,
    detected: &[[f64; 2]],
    origin: usize,
    reprojected: &[Option<[f64; 2]>],
    caption: &str,
) -> Result<()> {
    let (w, h, rgb) = mark_view(frame, detected, origin, reprojected);
    let legend =
        [([0, 255, 0], "detected corner +"), ([255, 255, 0], "origin corner +"), ([255, 0, 0], "reprojected, box")];
    let shown = if reprojected.is_empty() { &legend[..2] } else { &legend[..] };
    lumetric::io::preview::write_captioned_png(path, w, h, &rgb, caption, shown)?;
    Ok(())
}

/// The frame as RGB (`(width, height, 3 bytes a pixel)`) with the detected corners
/// (green, the labelled origin `origin` yellow) and the reprojected points (red boxes).
pub(crate) fn mark_view(
    frame: &Frame,
    detected: &[[f64; 2]],
    origin: usize,
    reprojected: &[Option<[f64; 2]>],
) -> (usize, usize, Vec<u8>) {
    let img = frame.to_f32();
    let (w, h) = img.size();
    let max = img.as_slice().iter().copied().fold(1.0f32, f32::max);
    let mut rgb: Vec<u8> = img.as_slice().iter().flat_map(|&v| [(v / max * 255.0) as u8; 3]).collect();
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
            let i = 3 * (y as usize * w + x as usize);
            rgb[i..i + 3].copy_from_slice(&c);
        }
    };
    // Marks scale with the image so they stay visible when it is shown small.
    let arm = (w.max(h) / 100).max(6) as i64;
    let box_ = arm / 2;
    for (i, p) in detected.iter().enumerate() {
        let (x, y) = (p[0].round() as i64, p[1].round() as i64);
        let c = if i == origin { [255, 255, 0] } else { [0, 255, 0] };
        for d in -arm..=arm {
            for t in 0..2 {
                put(x + d, y + t, c);
                put(x + t, y + d, c);
            }
        }
    }
    for p in reprojected.iter().flatten() {
        let (x, y) = (p[0].round() as i64, p[1].round() as i64);
        for d in -box_..=box_ {
            put(x + d, y - box_, [255, 0, 0]);
            put(x + d, y + box_, [255, 0, 0]);
            put(x - box_, y + d, [255, 0, 0]);
            put(x + box_, y + d, [255, 0, 0]);
        }
    }
    (w, h, rgb)
}

/// The caption of the per-view PNGs of `calibrate rig` and `calibrate camera`.
const RIG_CAPTION: &str = "board corners: detected and reprojected";

/// Runs `lumetric calibrate camera`.
pub fn camera(args: &CameraArgs) -> Result<()> {
    let t0 = Instant::now();
    let board = args.common.flags.board()?;
    let mut files = Vec::new();
    for p in &args.images {
        if p.is_dir() {
            for n in lumetric::capture::load::list_images(p)? {
                files.push(p.join(n));
            }
        } else {
            files.push(p.clone());
        }
    }
    if files.len() < 3 {
        bail!("{} images, expected at least 3 views of the board at different tilts", files.len());
    }
    lumetric::limits::check_count("calibrate camera images", files.len(), lumetric::limits::Limit::Views)?;
    let inputs: Vec<&Path> = args.images.iter().map(PathBuf::as_path).collect();
    let mut out = OutDir::new(&args.common.out, &inputs)?;
    out.add_inputs(&files)?;
    let policy = if args.common.grey { ColorPolicy::ToGrey } else { ColorPolicy::Strict };
    let found: Vec<(Frame, BoardCorners)> = files
        .par_iter()
        .map(|f| {
            let frame = lumetric::io::read_frame_with(f, policy)?;
            let c = board.detect(&frame).with_context(|| format!("{}", f.display()))?;
            Ok((frame, c))
        })
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<_>>()?;
    let (w, h) = found[0].0.size();
    for (f, (frame, _)) in files.iter().zip(&found) {
        if frame.size() != (w, h) {
            bail!("{}: {}x{}, the first image is {w}x{h}", f.display(), frame.size().0, frame.size().1);
        }
    }
    let views: Vec<BoardView> = found
        .iter()
        .map(|(_, c)| BoardView { object: c.object_points(board.square_mm), image: c.corners.clone() })
        .collect();
    let cal: CameraCalibration = calibrate_camera(&views, w as u32, h as u32, &camera_opts(&args.common))?;
    for (i, (f, (frame, c))) in files.iter().zip(&found).enumerate() {
        let reproj: Vec<Option<[f64; 2]>> =
            views[i].object.iter().map(|o| project(&cal.camera, &cal.poses[i], o)).collect();
        let stem = f.file_stem().map_or_else(|| format!("{i}"), |s| s.to_string_lossy().into_owned());
        draw_view(
            &out.join(format!("view_{i:02}_{stem}.png")),
            frame,
            &c.corners,
            origin_index(&c.labels),
            &reproj,
            RIG_CAPTION,
        )?;
    }
    let mut fs = FileStorage::new("camera");
    let k = cal.camera.k_matrix();
    fs.insert("camera_matrix", FsNode::Matrix(FsMatrix::new(3, 3, k.transpose().as_slice().to_vec())));
    fs.insert(
        "distortion_coefficients",
        FsNode::Matrix(FsMatrix::new(1, 5, cal.camera.distortion.to_array().to_vec())),
    );
    fs.insert("image_width", FsNode::Int(i64::from(cal.camera.width)));
    fs.insert("image_height", FsNode::Int(i64::from(cal.camera.height)));
    fs.insert("avg_reprojection_error", FsNode::Real(cal.rms_px));
    for (name, text) in [("camera.yml", fs.to_yaml_string()), ("camera.xml", fs.to_xml_string())] {
        lumetric::io::write_atomic(&out.join(name), |f| std::io::Write::write_all(f, text.as_bytes()))?;
    }
    let cam_toml = toml::to_string(&cal.camera)?;
    lumetric::io::write_atomic(&out.join("camera.toml"), |f| std::io::Write::write_all(f, cam_toml.as_bytes()))?;
    let s = &cal.std_errors;
    let report = json!({
        "views_used": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "corners_per_view": found.iter().map(|(_, c)| c.corners.len()).collect::<Vec<_>>(),
        "camera_rms_px": cal.rms_px,
        "per_view_camera_rms_px": cal.per_view_rms_px,
        "outlier_views": cal.outlier_views,
        "camera": intrinsics_json(&cal.camera),
        "std_errors": {"fx": s.fx, "fy": s.fy, "cx": s.cx, "cy": s.cy, "k1": s.k1, "k2": s.k2, "p1": s.p1, "p2": s.p2, "k3": s.k3},
        "fix_k3": !args.common.free_k3,
        "board": board_json(&board),
        "elapsed_s": t0.elapsed().as_secs_f64(),
    });
    crate::util::write_summary(&out.join("report.json"), &report)?;
    let corners_json = json!({
        "board": board_json(&board),
        "camera_size": [w, h],
        "views": files.iter().zip(&found).zip(&views).map(|((f, (_, c)), v)| json!({
            "image": f.canonicalize().unwrap_or_else(|_| f.clone()),
            "labels": c.labels,
            "object_mm": v.object,
            "camera_px": c.corners,
        })).collect::<Vec<_>>(),
    });
    write_json(&out.join("corners.json"), &corners_json)?;
    let out = out.commit("calibrate camera")?;
    for &i in &cal.outlier_views {
        eprintln!(
            "warning: {} reprojects with {:.3} px RMS, over 3× the median view and 0.1 px: check its corners (view PNG) or drop it",
            files[i].display(),
            cal.per_view_rms_px[i]
        );
    }
    crate::say!(
        "Calibrated the camera from {} views: RMS {:.3} px; fx {:.1} ± {:.1}, fy {:.1} ± {:.1}, cx {:.1} ± {:.1}, cy {:.1} ± {:.1} px; \
         camera.yml, camera.xml, camera.toml, report.json, corners.json and a PNG per view in {}",
        files.len(),
        cal.rms_px,
        cal.camera.fx,
        s.fx,
        cal.camera.fy,
        s.fy,
        cal.camera.cx,
        s.cx,
        cal.camera.cy,
        s.cy,
        out.display()
    );
    Ok(())
}
