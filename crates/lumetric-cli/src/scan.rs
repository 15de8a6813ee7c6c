//! `lumetric scan`: project every pattern, capture, write a capture folder that
//! `decode` reads unchanged, and optionally go on to maps and a cloud.
//!
//! The patterns come from the `patterns` command's own code (any codec, `--lut`,
//! `--exposures`) or from a folder it wrote (`--patterns DIR`). The devices: the
//! virtual rig (`--virtual`), or a projector window (`--display`) with a camera
//! (`--camera-command`, `--camera aravis:ID` where built with the `aravis` feature,
//! `--camera v4l2:/dev/videoN` with the `v4l2` feature).
//!
//! `--out DIR` gets `DIR/capture` (frames, patterns, capture.toml, scan.json), and with
//! `--decode` `DIR/decoded`, with `--reconstruct` `DIR/cloud`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser};
use lumetric_live::{Camera, LiveRig, Projector};
use serde_json::json;

use crate::outdir::OutDir;
use crate::patterns::{AxesArg, CodecArg, PatternsArgs, UnwrapArg};
use crate::util::parse_size;

/// Built-in scenes for `--virtual`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VirtualScene {
    /// Plane with a box, a step and a sphere; 1280x1024 camera, 1024x768 projector (the demo's).
    Demo,
    /// The same scene at 320x256 camera pixels (fast).
    Small,
    /// A concave corner with inter-reflections; 320x256 camera, 256x192 projector.
    Corner,
    /// With --calibration (its default): the printed board of --board at one pose after
    /// another before the calibration rig (1280x1024 camera, 1024x768 projector).
    Board,
}

/// Options of `lumetric scan`.
#[derive(Debug, Args)]
pub struct ScanArgs {
    /// Output folder: DIR/capture (frames, patterns, capture.toml, scan.json), DIR/decoded, DIR/cloud.
    #[arg(long)]
    pub out: PathBuf,
    /// Scan the simulator's virtual rig instead of devices (no hardware).
    #[arg(long = "virtual")]
    pub virtual_rig: bool,
    /// With --virtual: the scene (default demo; with --calibration, board: the other
    /// scenes show no board, so every pose is refused).
    #[arg(long, value_enum, requires = "virtual_rig")]
    pub scene: Option<VirtualScene>,
    /// With --virtual: the noise seed.
    #[arg(long, default_value_t = 1, requires = "virtual_rig")]
    pub seed: u64,
    /// The projector window's monitor: an index or part of a name from `lumetric devices`.
    #[arg(long, conflicts_with = "virtual_rig")]
    pub display: Option<String>,
    /// A decorated window of the projector's size instead of full screen (debug: no mode check).
    #[arg(long, requires = "display")]
    pub windowed: bool,
    /// Projector size WxH (the monitor's mode must match; --virtual takes the rig's).
    #[arg(long = "projector-px", aliases = ["projector", "projector-size"], value_parser = parse_size, default_value = "1024x768")]
    pub projector: (u32, u32),
    /// A capture command run per frame: `{path}` is the file it must write (PNG/TIFF, 8/16-bit
    /// grey), `{index}` the frame number, e.g. 'gphoto2 --capture-image-and-download --filename {path}'.
    #[arg(long, conflicts_with = "virtual_rig")]
    pub camera_command: Option<String>,
    /// With --camera-command: the file type it writes (png, tif, tiff).
    #[arg(long, default_value = "png", requires = "camera_command")]
    pub camera_ext: String,
    /// The longest one frame may take, ms (default 30000 for --camera-command, 2000 for
    /// --camera; with a hardware --trigger, how long to wait for the pulse).
    #[arg(long, conflicts_with = "virtual_rig")]
    pub camera_timeout_ms: Option<u64>,
    /// The camera: `aravis:ID` for a GenICam camera (built with the `aravis` feature;
    /// `aravis:` for the first, ID from `lumetric devices` or a GigE Vision camera's IP
    /// address), `v4l2:/dev/videoN` for a V4L2 camera (built with the `v4l2` feature).
    #[arg(long, conflicts_with_all = ["virtual_rig", "camera_command"])]
    pub camera: Option<String>,
    /// With --camera aravis:…: how each frame is triggered: `auto` (the software trigger
    /// where the camera has one, else free-running), `free-run`, `software` (TriggerSoftware
    /// per frame) or a hardware line `LineN` (a photodiode or the projector's sync out wired
    /// to the camera: each frame waits up to --camera-timeout-ms for the pulse).
    #[arg(long, default_value = "auto", requires = "camera")]
    pub trigger: String,
    /// The camera's base exposure time, µs (relative exposures of --exposures scale it).
    #[arg(long)]
    pub exposure_us: Option<f64>,
    /// The camera's gain, dB.
    #[arg(long)]
    pub gain_db: Option<f64>,
    /// The camera's pixel format: Mono8, Mono12 or Mono16.
    #[arg(long)]
    pub pixel_format: Option<String>,
    /// Wait after each pattern is on screen before the camera is triggered, ms
    /// (default 100 for a projector window, 0 for --virtual).
    #[arg(long)]
    pub settle_ms: Option<u64>,
    /// Grabs that time out are retried this many times per frame.
    #[arg(long, default_value_t = 2)]
    pub retries: u32,
    /// Project this pattern folder (from `lumetric patterns`) instead of making one.
    #[arg(long, conflicts_with_all = ["codec", "steps", "ladder", "axes", "block_px", "period_px", "inverse", "lut", "exposures", "members"])]
    pub patterns: Option<PathBuf>,
    /// The code (as `lumetric patterns --codec`).
    #[arg(long, value_enum)]
    pub codec: Option<CodecArg>,
    /// Phase: steps per fringe count.
    #[arg(long)]
    pub steps: Option<u32>,
    /// Phase: fringe counts, increasing.
    #[arg(long, value_delimiter = ',')]
    pub ladder: Option<Vec<u32>>,
    /// Phase: the unwrapping rule.
    #[arg(long, value_enum, default_value = "ladder")]
    pub unwrap: UnwrapArg,
    /// Coded axes (default xy; phase: x).
    #[arg(long, value_enum)]
    pub axes: Option<AxesArg>,
    /// Gray/hybrid: code blocks of this many projector px.
    #[arg(long)]
    pub block_px: Option<u32>,
    /// Hybrid: the fringe period, projector px.
    #[arg(long)]
    pub period_px: Option<u32>,
    /// Hybrid: also project the inverse of every Gray frame.
    #[arg(long)]
    pub inverse: bool,
    /// Ensemble: the member codes.
    #[arg(long, value_delimiter = ',')]
    pub members: Option<Vec<String>>,
    /// Write every pattern through this projector linearisation LUT.
    #[arg(long)]
    pub lut: Option<PathBuf>,
    /// Exposure bracketing: relative exposures, e.g. 1,4,16 (frame_NN_eK.png per exposure; decode fuses them).
    #[arg(long, value_delimiter = ',')]
    pub exposures: Option<Vec<f64>>,
    /// Go on to decode the capture into DIR/decoded.
    #[arg(long)]
    pub decode: bool,
    /// Go on to triangulate into DIR/cloud (implies --decode; needs --rig, or --virtual's true rig).
    #[arg(long)]
    pub reconstruct: bool,
    /// The rig calibration for --reconstruct (from `lumetric calibrate rig`).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Calibration walk: per pose a preview with the board's corners (DIR/preview.png),
    /// accept (y), reject (n) or finish (q) on stdin; each accepted pose is scanned with the
    /// Gray code into DIR/poses/pose_NN, then `calibrate rig` writes DIR/calibration.
    #[arg(long, requires = "board", conflicts_with_all = ["patterns", "lut", "exposures", "decode", "reconstruct", "rig", "members", "steps", "ladder", "period_px", "inverse"])]
    pub calibration: bool,
    /// With --calibration: stop after this many accepted poses (default 10; q finishes earlier).
    #[arg(long, requires = "calibration")]
    pub poses: Option<usize>,
    /// With --calibration: accept every pose whose board is found (for scripts).
    #[arg(long, requires = "calibration")]
    pub accept_all: bool,
    /// With --calibration: refuse a pose whose board (the outline of its detected corners)
    /// covers less than this fraction of the camera image.
    #[arg(long, default_value_t = 0.02)]
    pub min_cover_fraction: f64,
    /// With --calibration: also refine the distortion term k3 (held at 0 by default).
    #[arg(long, requires = "calibration")]
    pub free_k3: bool,
    /// With --calibration: the board (as `calibrate rig`'s flags).
    #[command(flatten)]
    pub board: Option<crate::calib_rig::BoardFlags>,
}

/// `scan`'s board flags (`calibrate rig`'s, flattened as an `Option`) are needed only
/// with `--calibration`: clap keeps a flattened group's required flags required even
/// when the group is optional, so `--board` and `--square` become optional here and
/// require each other (`--calibration` requires `--board`).
pub fn optional_board(c: clap::Command) -> clap::Command {
    c.mut_arg("board", |a| a.required(false).requires("square"))
        .mut_arg("square", |a| a.required(false).requires("board"))
}

/// A folder the scan uses: given, or made beside `--out` (then removed when dropped:
/// the patterns made by the `patterns` command's code, the command camera's scratch).
pub(crate) struct ScanFolder {
    pub(crate) path: PathBuf,
    made: bool,
}

impl ScanFolder {
    /// A folder the scan makes (removed when dropped).
    pub(crate) fn made(path: PathBuf) -> Self {
        Self { path, made: true }
    }
}

impl Drop for ScanFolder {
    fn drop(&mut self) {
        if self.made {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

pub(crate) fn pattern_folder(args: &ScanArgs, projector: (u32, u32), top: &Path) -> Result<ScanFolder> {
    if let Some(p) = &args.patterns {
        return Ok(ScanFolder { path: p.clone(), made: false });
    }
    let codec = args.codec.unwrap_or(CodecArg::Gray);
    let axes = args.axes.unwrap_or(if codec == CodecArg::Phase { AxesArg::X } else { AxesArg::Xy });
    let path = top.join(format!(".scan-patterns-{}", std::process::id()));
    let p = PatternsArgs {
        codec,
        steps: args.steps.unwrap_or(if codec == CodecArg::Hybrid { 4 } else { 3 }),
        ladder: args.ladder.clone(),
        unwrap: args.unwrap,
        projector,
        axes,
        out: path.clone(),
        lut: args.lut.clone(),
        period_px: args.period_px,
        block_px: args.block_px,
        inverse: args.inverse,
        exposures: args.exposures.clone(),
        members: args.members.clone(),
        separation: crate::patterns::SeparationFlags {
            separation: None,
            separation_period: None,
            separation_shifts: None,
        },
        weights: None,
        projector_gamma: None,
        gamma: 2.2,
    };
    let folder = ScanFolder { path, made: true };
    // The patterns command's checks and messages, into a hidden folder removed after the scan.
    let quiet = crate::util::json_mode();
    crate::util::start(true);
    let made = crate::patterns::run(&p);
    crate::util::start(quiet);
    made?;
    Ok(folder)
}

pub(crate) fn virtual_rig(args: &ScanArgs) -> Result<lumetric_sim::VirtualRig> {
    let opts = lumetric_sim::SimOptions { seed: args.seed, ..lumetric_sim::SimOptions::default() };
    opts.validate()?;
    Ok(match args.scene.unwrap_or(VirtualScene::Demo) {
        VirtualScene::Board => bail!("--scene board: the board is for --calibration (add it, or pick another --scene)"),
        VirtualScene::Demo => lumetric_sim::scenes::demo_rig_with(opts)?,
        VirtualScene::Small => lumetric_sim::scenes::small_demo_rig_with(opts)?,
        VirtualScene::Corner => {
            let c = lumetric_sim::scenes::corner_options();
            lumetric_sim::scenes::corner_rig(lumetric_sim::SimOptions {
                seed: args.seed,
                gain_e_per_dn: opts.gain_e_per_dn,
                read_noise_dn: opts.read_noise_dn,
                ..c
            })?
        }
    })
}

/// Applies --exposure-us, --gain-db and --pixel-format to a camera that takes them.
pub(crate) fn configure(camera: &mut dyn Camera, args: &ScanArgs) -> Result<()> {
    if let Some(us) = args.exposure_us {
        crate::util::positive("--exposure-us", us)?;
        camera.set_exposure_us(us).context("--exposure-us")?;
    }
    if let Some(db) = args.gain_db {
        if !db.is_finite() {
            bail!("--gain-db: must be a number, got {db}");
        }
        camera.set_gain_db(db).context("--gain-db")?;
    }
    if let Some(f) = &args.pixel_format {
        let want = lumetric_live::PixelFormat::parse(f).map_err(|e| anyhow::anyhow!("--pixel-format: {e}"))?;
        if want != camera.pixel_format() {
            bail!(
                "--pixel-format {f}: {} delivers {} (set the format with --camera aravis:…)",
                camera.describe(),
                camera.pixel_format().name()
            );
        }
    }
    Ok(())
}

pub(crate) fn open_projector(args: &ScanArgs) -> Result<Box<dyn Projector>> {
    let settle = Duration::from_millis(args.settle_ms.unwrap_or(100));
    let Some(display) = &args.display else {
        bail!("scan needs a projector: --display N (a monitor from `lumetric devices`) or --virtual")
    };
    #[cfg(feature = "window")]
    {
        use lumetric_live::window::{MonitorChoice, WindowProjector, WindowSpec};
        let spec = WindowSpec {
            monitor: MonitorChoice::parse(display),
            size: args.projector,
            settle,
            windowed: args.windowed,
        };
        Ok(Box::new(WindowProjector::open(spec)?))
    }
    #[cfg(not(feature = "window"))]
    {
        let _ = settle;
        bail!("--display {display}: this lumetric was built without the projector window (feature `window`)")
    }
}

pub(crate) fn open_camera(args: &ScanArgs, scratch: &Path) -> Result<Box<dyn Camera>> {
    if let Some(cmd) = &args.camera_command {
        let timeout = Duration::from_millis(args.camera_timeout_ms.unwrap_or(30_000).max(1));
        let c = lumetric_live::command::CommandCamera::new(cmd, scratch, &args.camera_ext, timeout)?;
        return Ok(Box::new(c));
    }
    if let Some(path) = args.camera.as_deref().and_then(|c| c.strip_prefix("v4l2:")) {
        let id = args.camera.as_deref().unwrap_or_default();
        if args.trigger != "auto" {
            bail!("--trigger {}: a V4L2 camera is free-running (--trigger is for --camera aravis:…)", args.trigger);
        }
        #[cfg(feature = "v4l2")]
        {
            let timeout = Duration::from_millis(args.camera_timeout_ms.unwrap_or(2_000).max(1));
            let cam = lumetric_live::v4l2::V4l2Camera::open(Path::new(path), timeout)
                .with_context(|| format!("--camera {id}"))?;
            return Ok(Box::new(cam));
        }
        #[cfg(not(feature = "v4l2"))]
        {
            let _ = path;
            bail!("--camera {id}: this lumetric was built without V4L2 support (build with --features v4l2)")
        }
    }
    if let Some(id) = &args.camera {
        let Some(rest) = id.strip_prefix("aravis:") else {
            bail!("--camera {id}: expected aravis:ID (a GenICam camera; aravis: for the first) or v4l2:/dev/videoN")
        };
        #[cfg(feature = "aravis")]
        {
            let format = args.pixel_format.as_deref().map(lumetric_live::PixelFormat::parse).transpose()?;
            let trigger =
                lumetric_live::TriggerChoice::parse(&args.trigger).map_err(|e| anyhow::anyhow!("--trigger: {e}"))?;
            let timeout = Duration::from_millis(args.camera_timeout_ms.unwrap_or(2_000).max(1));
            let which = (!rest.is_empty()).then_some(rest);
            let cam = lumetric_live::genicam::GenicamCamera::open_with(which, format, &trigger, timeout)
                .with_context(|| format!("--camera {id}"))?;
            return Ok(Box::new(cam));
        }
        #[cfg(not(feature = "aravis"))]
        {
            let _ = rest;
            bail!("--camera {id}: this lumetric was built without GenICam support (build with --features aravis)")
        }
    }
    bail!("scan needs a camera: --camera-command 'TOOL … {{path}}', --camera aravis:ID, --camera v4l2:/dev/videoN, or --virtual")
}

/// Runs a subcommand's own argument parser and code (`decode`, `reconstruct`).
fn parse_sub<T: clap::Args + clap::FromArgMatches>(argv: &[&str]) -> Result<T> {
    #[derive(Parser)]
    struct Wrap<A: clap::Args> {
        #[command(flatten)]
        a: A,
    }
    Ok(Wrap::<T>::try_parse_from(argv).map_err(|e| anyhow::anyhow!("internal: {}", e.to_string().trim()))?.a)
}

pub(crate) fn read_json(path: &Path) -> serde_json::Value {
    std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(serde_json::Value::Null)
}

/// Runs `lumetric scan`.
pub fn run(args: &ScanArgs) -> Result<()> {
    if args.calibration {
        return crate::scan_calibration::run(args);
    }
    if args.board.is_some() {
        bail!("--board describes the calibration board: add --calibration (or leave out --board and --square)");
    }
    if let Some(e) = &args.exposures {
        lumetric::photometry::fusion::check_exposures("--exposures", e)?;
    }
    if args.reconstruct && !args.virtual_rig && args.rig.is_none() {
        bail!("--reconstruct needs --rig RIG.toml (from `lumetric calibrate rig`), or --virtual");
    }
    let top = args.out.clone();
    std::fs::create_dir_all(&top).with_context(|| format!("--out {}", top.display()))?;
    let capture_dir = top.join("capture");

    // The devices (the virtual rig's projector size sets the patterns').
    if !args.virtual_rig && args.display.is_none() {
        bail!("scan needs a projector: --display N (a monitor from `lumetric devices`) or --virtual");
    }
    let scratch = ScanFolder { path: top.join(format!(".scan-grabs-{}", std::process::id())), made: true };
    let mut truth = None;
    let (projector, mut camera): (Box<dyn Projector>, Box<dyn Camera>) = if args.virtual_rig {
        let rig = virtual_rig(args)?;
        let settle = Duration::from_millis(args.settle_ms.unwrap_or(0));
        let (p, c) = lumetric_live::virtual_rig::virtual_pair(rig, settle);
        truth = Some((c.true_rig(), c.ground_truth()));
        (Box::new(p), Box::new(c))
    } else {
        // The camera first: its errors come before the projector window takes the screen.
        std::fs::create_dir_all(&scratch.path).with_context(|| format!("{}", scratch.path.display()))?;
        let c = open_camera(args, &scratch.path)?;
        (open_projector(args)?, c)
    };
    configure(camera.as_mut(), args)?;
    let folder = pattern_folder(args, projector.size(), &top)?;
    let mut rig = LiveRig::new(projector, camera, args.retries);

    let inputs: Vec<&Path> = args.patterns.iter().chain(&args.lut).chain(&args.rig).map(PathBuf::as_path).collect();
    let out = OutDir::new(&capture_dir, &inputs)?;
    let total = lumetric_live::scan::read_pattern_manifest(&folder.path)?.frames.len();
    let pb = crate::util::progress("scanning", total as u64);
    let report = lumetric_live::scan::scan_folder(&mut rig, &folder.path, out.path(), &mut |done, _| {
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    drop(scratch);
    let report = report?;
    if let Some((true_rig, gt)) = &truth {
        true_rig.save_toml(&out.join("rig.toml"))?;
        let meta = |unit, what| lumetric::io::TiffMeta { unit, what, nan: "not lit" };
        let o = out.path();
        let w = lumetric::io::write_tiff_f32_described;
        w(&o.join("truth_proj_x.tiff"), &gt.proj_x, &meta("projector px", "true projector column"))?;
        w(&o.join("truth_proj_y.tiff"), &gt.proj_y, &meta("projector px", "true projector row"))?;
        w(&o.join("truth_depth.tiff"), &gt.depth, &meta("mm", "true depth z along the camera axis"))?;
    }
    let capture = out.commit("scan")?;
    drop(folder);

    let l = &report.latency;
    crate::say!(
        "scanned {} frames ({} patterns{}) with {} and {} in {:.2} s: latency {:.1}/{:.1}/{:.1} ms (min/median/max), \
         {} retried; capture in {}",
        report.frames,
        report.patterns,
        if report.exposures.len() > 1 { format!(", {} exposures", report.exposures.len()) } else { String::new() },
        report.projector,
        rig.camera.describe(),
        report.total_s,
        l.min_ms,
        l.median_ms,
        l.max_ms,
        report.retried_frames,
        capture.display()
    );

    let mut summary = json!({
        "frames": report.frames,
        "patterns": report.patterns,
        "projector": report.projector,
        "projector_px": report.projector_px,
        "camera_px": report.camera_px,
        "camera": report.camera_settings,
        "exposures": report.exposures,
        "settle_ms": report.settle_ms,
        "latency_ms": {"min": l.min_ms, "median": l.median_ms, "max": l.max_ms},
        "retried_frames": report.retried_frames,
        "scan_s": report.total_s,
        "capture": capture.display().to_string(),
    });
    if args.decode || args.reconstruct {
        let decoded = top.join("decoded");
        let (c, d) = (capture.display().to_string(), decoded.display().to_string());
        let a: crate::decode::DecodeArgs = parse_sub(&["decode", &c, "--out", &d])?;
        crate::decode::run(&a)?;
        summary["decoded"] = json!(d);
        summary["decode"] = read_json(&decoded.join("decode.json"));
        if args.reconstruct {
            let cloud = top.join("cloud");
            let rig_path = args.rig.clone().unwrap_or_else(|| capture.join("rig.toml"));
            let (r, o) = (rig_path.display().to_string(), cloud.display().to_string());
            let a: crate::reconstruct::ReconstructArgs = parse_sub(&["reconstruct", &d, "--rig", &r, "--out", &o])?;
            crate::reconstruct::run(&a)?;
            summary["cloud"] = json!(o);
            summary["reconstruct"] = read_json(&cloud.join("reconstruct.json"));
        }
    }
    crate::util::summary(summary);
    Ok(())
}
