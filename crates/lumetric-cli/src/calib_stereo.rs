//! `lumetric calibrate stereo`: two cameras from chessboard image pairs (and the
//! projector from Gray-code captures, when given) → a two-camera rig file and report.
//!
//! Pairs are images of the same name (file stem) in the two folders; an image
//! of camera 1 without a partner calibrates camera 1 only. The board is found
//! in every image by [`detect_board`], the one place a board detector is
//! chosen. With `--projector-captures`, the projector is calibrated against
//! camera 1 from those capture folders exactly as `calibrate rig` does, and
//! added to the rig as `projector_from_camera1`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use lumetric::calib::camera::{BoardView, CameraCalibOptions};
use lumetric::calib::chessboard::{BoardCorners, ChessboardError};
use lumetric::calib::procam::{calibrate_procam_with, Board, ProCamView};
use lumetric::calib::stereo::{StereoCalibration, StereoOptions};
use lumetric::calib::stereo_pair::{calibrate_camera_pair, intrinsics_json, pair_images, pair_report, pose_json};
use lumetric::capture::load::load_capture;
use lumetric::codec::{Codec, FrameKind};
use lumetric::frames::Frame;
use lumetric::geom::rig::RigMetadata;
use lumetric::geom::stereo_rig::{StereoProjector, StereoRig};
use lumetric::io::ColorPolicy;
use lumetric::limits::{self, Limit};
use rayon::prelude::*;
use serde_json::json;

use crate::calib_rig::BoardArgs;
use crate::outdir::OutDir;

/// Options of `lumetric calibrate stereo`.
#[derive(Debug, Args)]
pub struct StereoArgs {
    /// Folder of camera 1's board images.
    #[arg(long)]
    pub camera1: PathBuf,
    /// Folder of camera 2's board images, named as camera 1's (the same name is the same board pose).
    #[arg(long)]
    pub camera2: PathBuf,
    /// Gray-code capture folders of camera 1, one per board pose, to calibrate the projector too
    /// (as `calibrate rig` takes them). Put this option after the others.
    #[arg(long = "projector-captures", value_name = "DIR", num_args = 1..)]
    pub projector_captures: Vec<PathBuf>,
    /// How the projector capture folders are read (as `calibrate rig` reads them).
    #[command(flatten)]
    pub capture: crate::calib_rig::ProjectorCaptureArgs,
    /// Shared options.
    #[command(flatten)]
    pub common: BoardArgs,
}

/// Finds the calibration board in a frame: the one function every stereo view goes
/// through, so that another board kind (ChArUco) plugs in here.
pub fn detect_board(board: &Board, frame: &Frame) -> Result<BoardCorners, ChessboardError> {
    board.detect(frame)
}

fn load_projector_view(dir: &Path, args: &StereoArgs, policy: ColorPolicy) -> Result<ProCamView> {
    let layout = args.capture.layout()?;
    let capture = load_capture(dir, layout, policy)?;
    let white = capture
        .kinds
        .iter()
        .position(|k| *k == FrameKind::White)
        .with_context(|| format!("{}: the capture has no white frame to find the chessboard in", dir.display()))?;
    let white = lumetric::io::read_frame_with(&capture.files[white], policy)?;
    let codec = capture.manifest.codec()?;
    let corr = codec.decode(&capture.frames, &capture.kinds).with_context(|| format!("{}", dir.display()))?;
    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    Ok(ProCamView { name, white, corr })
}

/// Runs `lumetric calibrate stereo`.
pub fn run(args: &StereoArgs) -> Result<()> {
    let t0 = Instant::now();
    // Every board flag checked (chessboard or ChArUco) before anything is read or created.
    let board = args.common.flags.board()?;
    let square = board.square_mm;
    args.capture.check()?;
    limits::check_count("--projector-captures", args.projector_captures.len(), Limit::Views)?;
    let paired = pair_images(&args.camera1, "--camera1", &args.camera2, "--camera2")?;
    let pairs = paired.pairs();
    let firsts = &paired.camera1;
    let seconds: Vec<&PathBuf> = paired.camera2.iter().flatten().collect();
    let mut inputs: Vec<&Path> = vec![&args.camera1, &args.camera2];
    inputs.extend(args.projector_captures.iter().map(PathBuf::as_path));
    let mut out = OutDir::new(&args.common.out, &inputs)?;
    out.add_inputs(firsts.iter().map(|(_, p)| p).chain(seconds.iter().copied()).cloned().collect::<Vec<_>>())?;

    let policy = if args.common.grey { ColorPolicy::ToGrey } else { ColorPolicy::Strict };
    let pb = crate::util::progress("finding the board in the images", (firsts.len() + seconds.len()) as u64);
    let detect = |path: &Path| -> Result<(Frame, BoardCorners)> {
        pb.inc(1);
        let frame = lumetric::io::read_frame_with(path, policy)?;
        let c = detect_board(&board, &frame).with_context(|| path.display().to_string())?;
        Ok((frame, c))
    };
    // Camera 1's images, then camera 2's partners (None: camera 1 only).
    let found1: Vec<(Frame, BoardCorners)> = firsts.par_iter().map(|(_, p)| detect(p)).collect::<Result<_>>()?;
    let found2: Vec<Option<(Frame, BoardCorners)>> =
        paired.camera2.par_iter().map(|p| p.as_deref().map(detect).transpose()).collect::<Result<_>>()?;
    pb.finish_and_clear();
    let size_of = |f: &Frame| (f.size().0, f.size().1);
    let check_sizes = |flag: &str, items: Vec<(&PathBuf, (usize, usize))>| -> Result<(u32, u32)> {
        let Some((p0, s0)) = items.first().copied() else { bail!("{flag}: no images") };
        for (p, s) in &items {
            if *s != s0 {
                bail!("{}: {}x{}, {} is {}x{}; expected one camera", p.display(), s.0, s.1, p0.display(), s0.0, s0.1);
            }
        }
        Ok((u32::try_from(s0.0)?, u32::try_from(s0.1)?))
    };
    let size1 = check_sizes("--camera1", firsts.iter().zip(&found1).map(|((_, p), (f, _))| (p, size_of(f))).collect())?;
    let size2 = check_sizes(
        "--camera2",
        paired.camera2.iter().zip(&found2).filter_map(|(p, f)| Some((p.as_ref()?, size_of(&f.as_ref()?.0)))).collect(),
    )?;
    let view = |c: &BoardCorners| BoardView { object: c.object_points(square), image: c.corners.clone() };
    let views1: Vec<BoardView> = found1.iter().map(|(_, c)| view(c)).collect();
    let views2: Vec<BoardView> = found2
        .iter()
        .map(|f| f.as_ref().map_or(BoardView { object: vec![], image: vec![] }, |(_, c)| view(c)))
        .collect();
    let cam_opts = CameraCalibOptions { fix_k3: !args.common.free_k3, ..CameraCalibOptions::default() };
    let opts = StereoOptions { camera: cam_opts, projector: cam_opts, ..StereoOptions::default() };
    let cal = calibrate_camera_pair(&views1, &views2, size1, size2, &opts).context("calibrating the two cameras")?;
    let units = "mm".to_string();

    // The projector against camera 1, from its Gray-code captures.
    let projector_cal: Option<StereoCalibration> = if args.projector_captures.is_empty() {
        None
    } else {
        let views: Vec<ProCamView> =
            args.projector_captures.par_iter().map(|d| load_projector_view(d, args, policy)).collect::<Result<_>>()?;
        for v in &views {
            if v.white.size() != (size1.0 as usize, size1.1 as usize) {
                let (w, h) = v.white.size();
                bail!(
                    "--projector-captures {}: {w}x{h}, camera 1 is {}x{}; expected captures of camera 1",
                    v.name,
                    size1.0,
                    size1.1
                );
            }
        }
        let psize = views.first().map(|v| v.corr.projector_size).unwrap_or((0, 0));
        let corner_opts = args.capture.corner_options();
        let procam = calibrate_procam_with(&views, &[], &board, psize, &corner_opts, &opts)
            .context("calibrating the projector against camera 1 (--projector-captures)")?;
        Some(procam.calibration)
    };
    let rig = StereoRig {
        camera1: cal.camera,
        camera2: cal.projector,
        camera2_from_camera1: cal.projector_from_camera,
        projector: projector_cal
            .as_ref()
            .map(|p| StereoProjector { model: p.projector, projector_from_camera1: p.projector_from_camera }),
        units: units.clone(),
    };
    rig.validate()?;
    let comment = format!(
        "lumetric calibrate stereo: camera1 RMS {:.4} px, camera2 RMS {:.4} px, stereo RMS {:.4} px",
        cal.camera_rms_px, cal.projector_rms_px, cal.stereo_rms_px
    );
    let meta = RigMetadata { rms_px: Some(cal.stereo_rms_px), comment: Some(comment), ..RigMetadata::default() };
    let toml = rig.to_toml_string_with(&meta);
    lumetric::io::write_atomic(&out.join("rig2.toml"), |f| std::io::Write::write_all(f, toml.as_bytes()))?;

    let names: Vec<&str> = firsts.iter().map(|(s, _)| s.as_str()).collect();
    let mut board_report = crate::calib_rig::board_json(&board);
    board_report["units"] = json!(units);
    let corners1: Vec<usize> = found1.iter().map(|(_, c)| c.corners.len()).collect();
    let corners2: Vec<Option<usize>> = found2.iter().map(|f| f.as_ref().map(|(_, c)| c.corners.len())).collect();
    let mut report = pair_report(&cal, &names, &corners1, &corners2, &units);
    report["board"] = board_report;
    report["fix_k3"] = json!(!args.common.free_k3);
    if let Some(p) = &projector_cal {
        report["projector"] = intrinsics_json(&p.projector);
        report["projector_from_camera1"] = pose_json(&p.projector_from_camera, &units);
        report["projector_stereo_rms_px"] = json!(p.stereo_rms_px);
        report["projector_rms_px"] = json!(p.projector_rms_px);
        report["projector_views"] =
            json!(args.projector_captures.iter().map(|p| p.display().to_string()).collect::<Vec<_>>());
    }
    report["elapsed_s"] = json!(t0.elapsed().as_secs_f64());
    crate::util::write_summary(&out.join("report.json"), &report)?;
    let out = out.commit("calibrate stereo")?;
    for &i in &cal.outlier_views {
        if let Some(n) = names.get(i) {
            eprintln!("warning: view {n} reprojects with over 3× the median view's RMS: check its corners or drop it");
        }
    }
    crate::say!(
        "Calibrated two cameras from {pairs} pairs ({} views in all): stereo RMS {:.3} px (camera1 {:.3}, camera2 {:.3}); baseline {:.2} {units}, rotation {:.2}°{}; rig2.toml and report.json in {}",
        names.len(),
        cal.stereo_rms_px,
        cal.camera_rms_px,
        cal.projector_rms_px,
        rig.baseline(),
        rig.camera2_from_camera1.rotation_angle().to_degrees(),
        projector_cal.as_ref().map_or_else(String::new, |p| format!(
            "; projector stereo RMS {:.3} px, {:.2} {units} from camera 1",
            p.stereo_rms_px,
            p.projector_from_camera.translation.norm()
        )),
        out.display()
    );
    Ok(())
}
