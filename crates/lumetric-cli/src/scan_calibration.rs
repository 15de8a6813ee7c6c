//! `lumetric scan --calibration`: a walk through board poses that ends with `calibrate rig`.
//!
//! Per pose: the board under white light is grabbed, its corners detected and drawn
//! into `DIR/preview.png`; a pose whose board is not found, or covers less than
//! `--min-cover-fraction` of the image, is refused with one line and not saved. An
//! accepted pose (`y` on stdin, or `--accept-all`) is scanned with the Gray code
//! (columns and rows) into `DIR/poses/pose_NN`, the capture folder `calibrate rig`
//! reads; `n` rejects it, `q` (or the end of stdin) finishes. After `--poses N`
//! accepted poses (or `q`), `calibrate rig`'s own code calibrates from the pose folders
//! into `DIR/calibration` (rig.toml/yml/xml, report.json, corners.json, a PNG per view),
//! and `DIR/calibration_scan.json` holds the walk's summary (what `--json` prints).
//!
//! With `--virtual` the simulator's calibration rig (1280x1024 camera, 1024x768
//! projector, [`lumetric_sim::board::calib_rig_models`]) shows the board of `--board`
//! at one pose after another ([`lumetric_sim::board::board_poses_for`]), and its true
//! rig is written as `DIR/truth_rig.toml`.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use lumetric::calib::procam::{Board, MIN_VIEWS};
use lumetric::frames::Frame;
use lumetric::geom::camera::{CameraModel, Pose};
use lumetric::hw::ProCam;
use lumetric::image::Image;
use lumetric_live::virtual_rig::VirtualStage;
use lumetric_live::{Camera, LiveRig, PreviewKey, Projector};

/// How long the live preview waits for a key before it grabs the board again.
const LIVE_PREVIEW_WAIT: Duration = Duration::from_millis(50);
use lumetric_sim::board::BoardSpec;
use serde_json::json;

use crate::calib_rig::{draw_view, mark_view, origin_index, BoardArgs, ProjectorCaptureArgs, RigArgs};
use crate::outdir::OutDir;
use crate::scan::{ScanArgs, VirtualScene};

/// The user's answer for one pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Answer {
    Accept,
    Reject,
    Finish,
}

/// Reads `y`/`n`/`q` lines (any case, the words too) until one is understood; the end
/// of the input finishes.
fn ask(input: &mut dyn BufRead, pose: usize) -> Result<Answer> {
    loop {
        eprint!("pose {pose}: accept? [y]es, [n]o (move the board and try again), [q]uit and calibrate: ");
        let mut line = String::new();
        if input.read_line(&mut line).context("stdin")? == 0 {
            eprintln!();
            return Ok(Answer::Finish);
        }
        match line.trim().to_ascii_lowercase().as_str() {
            "y" | "yes" => return Ok(Answer::Accept),
            "n" | "no" | "r" => return Ok(Answer::Reject),
            "q" | "quit" => return Ok(Answer::Finish),
            other => eprintln!("\"{other}\": answer y, n or q"),
        }
    }
}

/// The fraction of a `w`×`h` image inside the convex hull of `points` (Andrew's
/// monotone chain, then the shoelace formula).
#[must_use]
pub fn hull_fraction(points: &[[f64; 2]], w: usize, h: usize) -> f64 {
    let mut p: Vec<[f64; 2]> = points.iter().copied().filter(|q| q[0].is_finite() && q[1].is_finite()).collect();
    if p.len() < 3 || w == 0 || h == 0 {
        return 0.0;
    }
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let it: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in it {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    let n = hull.len();
    let twice: f64 = (0..n).map(|i| cross([0.0, 0.0], hull[i], hull[(i + 1) % n])).sum();
    (0.5 * twice.abs()) / (w as f64 * h as f64)
}

/// What is in front of the camera between poses: the user moves the board, or the
/// virtual rig shows its next pose.
enum Stage {
    /// Real devices: the user moves the board.
    Live,
    /// The calibration rig with the board at one pose after another.
    Board(Box<BoardWalk>),
    /// A built-in scene without a board, shown this many more times.
    Scene { left: usize },
}

/// The virtual calibration rig's board poses.
struct BoardWalk {
    stage: VirtualStage,
    spec: BoardSpec,
    models: (CameraModel, CameraModel, Pose),
    poses: Vec<Pose>,
    opts: lumetric_sim::SimOptions,
}

impl Stage {
    /// Gets pose `k` in front of the camera; `false` when the virtual rig has no more.
    fn next_pose(&mut self, k: usize) -> Result<bool> {
        match self {
            Stage::Live => Ok(true),
            Stage::Board(walk) => {
                let BoardWalk { stage, spec, models, poses, opts } = walk.as_ref();
                let Some(pose) = poses.get(k) else { return Ok(false) };
                let opts = lumetric_sim::SimOptions { seed: opts.seed.wrapping_add(k as u64), ..opts.clone() };
                let rig = lumetric_sim::board::board_rig(spec, &models.0, &models.1, &models.2, pose, &opts)?;
                stage.set_rig(rig)?;
                Ok(true)
            }
            Stage::Scene { left } => {
                let more = *left > 0;
                *left = left.saturating_sub(1);
                Ok(more)
            }
        }
    }
}

/// The simulator's printed board for the flags' board.
fn sim_board(board: &Board) -> BoardSpec {
    match &board.charuco {
        Some(c) => BoardSpec::charuco(c.squares, c.square_mm, c.marker_mm, c.dictionary),
        None => BoardSpec { inner: board.inner, square_mm: board.square_mm, ..BoardSpec::default() },
    }
}

/// The devices of a virtual walk: the calibration rig showing the board at `attempts`
/// poses (or a built-in scene, which shows no board), and the true rig.
type Devices = (Box<dyn Projector>, Box<dyn Camera>, Stage, Option<lumetric::geom::rig::Rig>);

fn virtual_devices(args: &ScanArgs, board: &Board, attempts: usize) -> Result<Devices> {
    let settle = Duration::from_millis(args.settle_ms.unwrap_or(0));
    let scene = args.scene.unwrap_or(VirtualScene::Board);
    if scene != VirtualScene::Board {
        let rig = crate::scan::virtual_rig(args)?;
        let (p, c) = lumetric_live::virtual_rig::virtual_pair(rig, settle);
        let truth = c.true_rig();
        return Ok((Box::new(p), Box::new(c), Stage::Scene { left: attempts }, Some(truth)));
    }
    let opts = lumetric_sim::SimOptions { seed: args.seed, ..lumetric_sim::SimOptions::default() };
    opts.validate()?;
    let (camera, projector, pfc) = lumetric_sim::board::calib_rig_models();
    let spec = sim_board(board);
    let poses = lumetric_sim::board::board_poses_for(&spec, &camera, &projector, &pfc, attempts, args.seed);
    let Some(first) = poses.first() else {
        bail!("--board: the virtual rig finds no pose that shows the whole board to camera and projector (a smaller --square?)")
    };
    let rig = lumetric_sim::board::board_rig(&spec, &camera, &projector, &pfc, first, &opts)?;
    let truth = lumetric_sim::eval::true_rig(&rig);
    let (p, c) = lumetric_live::virtual_rig::virtual_pair(rig, settle);
    let stage =
        Stage::Board(Box::new(BoardWalk { stage: c.stage(), spec, models: (camera, projector, pfc), poses, opts }));
    Ok((Box::new(p), Box::new(c), stage, Some(truth)))
}

/// One pose's board found under white light, or why it is refused.
struct Preview {
    frame: Frame,
    found: Result<lumetric::calib::chessboard::BoardCorners, String>,
}

/// Shows white, grabs, detects the board and draws `preview` (the corners, if found).
fn preview<P: Projector, C: Camera>(
    rig: &mut LiveRig<P, C>,
    board: &Board,
    min_cover: f64,
    path: &Path,
) -> Result<Preview> {
    let (pw, ph) = rig.projector.size();
    let white = Image::new(pw as usize, ph as usize, 255u8);
    let frame = rig.capture(&white).context("grabbing the board under white light")?;
    let (w, h) = frame.size();
    let found = match board.detect(&frame) {
        Err(e) => Err(format!("no board found in the camera image ({e})")),
        Ok(c) => {
            let cover = hull_fraction(&c.corners, w, h);
            if cover < min_cover {
                Err(format!(
                    "the board covers {:.1} % of the image, less than --min-cover-fraction {min_cover} (bring it closer)",
                    100.0 * cover
                ))
            } else {
                Ok(c)
            }
        }
    };
    let (corners, origin) = match &found {
        Ok(c) => (c.corners.clone(), origin_index(&c.labels)),
        Err(_) => (Vec::new(), 0),
    };
    let tmp = path.with_extension("png.part");
    draw_view(&tmp, &frame, &corners, origin, &[], "calibration preview: the board's detected corners")?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}", path.display()))?;
    Ok(Preview { frame, found })
}

/// Runs `lumetric scan --calibration`.
pub fn run(args: &ScanArgs) -> Result<()> {
    let Some(flags) = &args.board else {
        bail!("--calibration needs the board: --board COLSxROWS (inner corners) or charuco, and --square (mm)")
    };
    let board = flags.board()?;
    if let Some(c) = args.codec {
        if c != crate::patterns::CodecArg::Gray {
            bail!("--codec: --calibration scans each pose with the Gray code (columns and rows); leave --codec out");
        }
    }
    if !(args.min_cover_fraction.is_finite() && (0.0..1.0).contains(&args.min_cover_fraction)) {
        bail!("--min-cover-fraction {}: expected a fraction of the image from 0 to below 1", args.min_cover_fraction);
    }
    let wanted = args.poses.unwrap_or(10);
    if wanted < MIN_VIEWS {
        bail!("--poses {wanted}: calibrate rig needs at least {MIN_VIEWS} poses");
    }
    let top = args.out.clone();
    let poses_dir = top.join("poses");
    let calib_dir = top.join("calibration");
    let scratch = crate::scan::ScanFolder::made(top.join(format!(".scan-grabs-{}", std::process::id())));
    let attempts = 2 * wanted + 5;
    let (projector, mut camera, mut stage, truth): Devices = if args.virtual_rig {
        virtual_devices(args, &board, attempts)?
    } else {
        if args.display.is_none() {
            bail!("scan needs a projector: --display N (a monitor from `lumetric devices`) or --virtual");
        }
        std::fs::create_dir_all(&scratch.path).with_context(|| format!("--out {}", top.display()))?;
        let c = crate::scan::open_camera(args, &scratch.path)?;
        (crate::scan::open_projector(args)?, c, Stage::Live, None)
    };
    crate::scan::configure(camera.as_mut(), args)?;
    std::fs::create_dir_all(&poses_dir).with_context(|| format!("--out {}", top.display()))?;
    let folder = crate::scan::pattern_folder(args, projector.size(), &top)?;
    let mut rig = LiveRig::new(projector, camera, args.retries);
    let preview_path = top.join("preview.png");

    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut accepted: Vec<PathBuf> = Vec::new();
    let (mut refused, mut rejected) = (Vec::new(), 0usize);
    let mut k = 0usize;
    let mut finished_by_user = false;
    while accepted.len() < wanted && stage.next_pose(k)? {
        let n = k + 1;
        k += 1;
        // A live preview in the projector's preview window until a key (with a window),
        // else one preview per pose.
        let (shot, key) = loop {
            let shot = preview(&mut rig, &board, args.min_cover_fraction, &preview_path)?;
            let (corners, origin) =
                shot.found.as_ref().map_or((&[][..], 0), |c| (&c.corners[..], origin_index(&c.labels)));
            let (w, h, rgb) = mark_view(&shot.frame, corners, origin, &[]);
            if !rig.projector.show_preview(&rgb, w, h)? || args.accept_all {
                break (shot, None);
            }
            if let Some(k) = rig.projector.take_key(LIVE_PREVIEW_WAIT)? {
                break (shot, Some(k));
            }
        };
        match key {
            Some(PreviewKey::Finish) => {
                finished_by_user = true;
                break;
            }
            Some(PreviewKey::Reject) => {
                eprintln!("pose {n}: rejected; not saved");
                rejected += 1;
                continue;
            }
            _ => {}
        }
        let corners = match shot.found {
            Err(why) => {
                eprintln!("pose {n}: refused, {why}; not saved (preview in {})", preview_path.display());
                refused.push(json!({"pose": n, "why": why}));
                continue;
            }
            Ok(c) => c,
        };
        let (w, h) = shot.frame.size();
        crate::say!(
            "pose {n}: {} corners, the board covers {:.1} % of the image; preview in {}",
            corners.corners.len(),
            100.0 * hull_fraction(&corners.corners, w, h),
            preview_path.display()
        );
        let answer = match key {
            Some(_) => Answer::Accept,
            None if args.accept_all => Answer::Accept,
            None => ask(&mut input, n)?,
        };
        match answer {
            Answer::Reject => {
                eprintln!("pose {n}: rejected; not saved");
                rejected += 1;
                continue;
            }
            Answer::Finish => {
                finished_by_user = true;
                break;
            }
            Answer::Accept => {}
        }
        let name = format!("pose_{:02}", accepted.len());
        let out = OutDir::new(&poses_dir.join(&name), &[])?;
        lumetric_live::scan::scan_folder(&mut rig, &folder.path, out.path(), &mut |_, _| {})?;
        let saved = out.commit("scan --calibration")?;
        crate::say!("pose {n}: accepted, saved as {}", saved.display());
        accepted.push(saved);
    }
    drop(folder);
    drop(scratch);
    if accepted.len() < MIN_VIEWS {
        bail!(
            "{} poses accepted ({} refused, {rejected} rejected{}), calibrate rig needs at least {MIN_VIEWS}:              scan again with the board at other tilts",
            accepted.len(),
            refused.len(),
            if finished_by_user { ", finished by the user" } else { "" }
        );
    }
    if let Some(t) = &truth {
        t.save_toml(&top.join("truth_rig.toml"))?;
    }

    // calibrate rig's own code on the pose folders.
    let rig_args = RigArgs {
        captures: accepted.clone(),
        capture: ProjectorCaptureArgs { layout: None, projector: None, window: 20 },
        camera_views: Vec::new(),
        common: BoardArgs { flags: flags.clone(), out: calib_dir.clone(), free_k3: args.free_k3, grey: false },
    };
    crate::calib_rig::rig(&rig_args)?;
    let report = crate::scan::read_json(&calib_dir.join("report.json"));
    let summary = json!({
        "poses_accepted": accepted.len(),
        "poses_refused": refused,
        "poses_rejected": rejected,
        "poses": accepted.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "preview": preview_path.display().to_string(),
        "calibration": calib_dir.display().to_string(),
        "rig": calib_dir.join("rig.toml").display().to_string(),
        "truth_rig": truth.as_ref().map(|_| top.join("truth_rig.toml").display().to_string()),
        "report": report,
    });
    crate::util::write_summary(&top.join("calibration_scan.json"), &summary)?;
    crate::say!(
        "calibrated from {} poses ({} refused, {rejected} rejected): rig in {}",
        accepted.len(),
        summary["poses_refused"].as_array().map_or(0, Vec::len),
        calib_dir.join("rig.toml").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{ask, hull_fraction, Answer};

    #[test]
    fn hull_fraction_is_the_area_of_the_outline() {
        // A 5x4 grid of points spanning 40x30 px (inner points do not count) in a 100x100 image.
        let grid: Vec<[f64; 2]> =
            (0..4).flat_map(|r| (0..5).map(move |c| [10.0 + 10.0 * c as f64, 20.0 + 10.0 * r as f64])).collect();
        assert!((hull_fraction(&grid, 100, 100) - 0.12).abs() < 1e-12);
        // A triangle, points in any order, one inside.
        let tri = [[0.0, 0.0], [5.0, 2.0], [0.0, 10.0], [10.0, 0.0]];
        assert!((hull_fraction(&tri, 10, 10) - 0.5).abs() < 1e-12);
        assert_eq!(hull_fraction(&[[1.0, 1.0], [2.0, 2.0]], 10, 10), 0.0);
        assert_eq!(hull_fraction(&[[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]], 10, 10), 0.0);
    }

    #[test]
    fn answers_read_from_lines() {
        let mut input: &[u8] = b"maybe\nY\nn\nq\n";
        assert_eq!(ask(&mut input, 1).unwrap(), Answer::Accept);
        assert_eq!(ask(&mut input, 2).unwrap(), Answer::Reject);
        assert_eq!(ask(&mut input, 3).unwrap(), Answer::Finish);
        assert_eq!(ask(&mut input, 4).unwrap(), Answer::Finish, "the end of the input finishes");
    }
}
