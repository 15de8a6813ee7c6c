//! `lumetric integral …`: synthetic aperture integral imaging — reconstruction at
//! any range, range search, range maps, fine position corrections.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use lumetric::image::Image;
use lumetric::integral::corrections::{apply, estimate_corrections, CorrectionOptions};
use lumetric::integral::homography::reconstruct_on_plane;
use lumetric::integral::presets::{self, HciViews};
use lumetric::integral::range::{range_search, RangeEstimate, RangeSearchOptions, Reliability};
use lumetric::integral::rangemap::{range_map, range_map_points, RangeMapOptions};
use lumetric::integral::{manifest, reconstruct, ElementalSet, ReconstructOptions, Rect, ShiftRounding};
use lumetric::io::ply::{write_cloud_ply, PlyFormat};
use lumetric::io::preview::{write_label_png, write_preview, PreviewOptions};
use lumetric::io::{write_pfm, write_tiff_f32};
use serde_json::json;

use crate::util::{prepare_out_dir, write_grey_png, write_json};

/// `lumetric integral` subcommands.
#[derive(Debug, Subcommand)]
pub enum IntegralCommand {
    /// Reconstruct the scene at one or more ranges (shift-and-sum, overlap-normalised).
    Reconstruct(ReconstructArgs),
    /// Find the range of a template chip of the reference view (SSE search over range).
    Range(RangeArgs),
    /// Segment the reference view (watershed) and range every segment into a range map.
    Rangemap(RangeMapArgs),
    /// Estimate fine position corrections from one target of known range; write a corrected manifest.
    Corrections(CorrectionsArgs),
}

/// Which reader to use for the elemental set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PresetArg {
    /// A lumetric elemental-set manifest (TOML).
    Manifest,
    /// HCI light-field benchmark folder: the centre row of 9 views.
    HciRow,
    /// HCI: the centre column of 9 views.
    HciColumn,
    /// HCI: the centre row and column, 17 views.
    HciCross,
    /// The VCR 5×5 SAII set ({x}_{y}.png, pitch 2 mm, f 35 mm).
    Vcr,
    /// JKU AOS thermal frames with poses (reconstruct on a world plane only).
    Aos,
}

/// Where the elemental images come from.
#[derive(Debug, Args)]
pub struct SetArgs {
    /// Manifest file, or the folder of a preset.
    pub set: PathBuf,
    /// How to read SET.
    #[arg(long, value_enum, default_value = "manifest")]
    pub preset: PresetArg,
    /// Round shifts to whole pixels (as the seed's peers do; SSE(z) then becomes a staircase).
    #[arg(long)]
    pub integer_shifts: bool,
}

/// Options of `lumetric integral reconstruct`.
#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// The set.
    #[command(flatten)]
    pub set: SetArgs,
    /// Ranges to reconstruct at, metres (comma-separated).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub range_m: Vec<f64>,
    /// A focal stack instead: MIN,MAX,COUNT ranges in equal steps of disparity.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub stack: Option<Vec<f64>>,
    /// AOS: the first and last frame index (e.g. 7,24).
    #[arg(long, value_delimiter = ',', default_values_t = [7, 24])]
    pub frames: Vec<usize>,
    /// AOS: horizontal field of view, degrees.
    #[arg(long, default_value_t = presets::AOS_FOV_DEG[0])]
    pub fov_deg: f64,
    /// AOS: reconstruct on the world plane z = Z (metres), one per value.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub plane_z: Vec<f64>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// Options of `lumetric integral range`.
#[derive(Debug, Args)]
pub struct RangeArgs {
    /// The set.
    #[command(flatten)]
    pub set: SetArgs,
    /// Template chip in the reference view, X,Y,W,H pixels.
    #[arg(long, value_delimiter = ',')]
    pub template: Vec<usize>,
    /// Search interval MIN,MAX, metres.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub z_range: Vec<f64>,
    /// Coarse scan steps (equal in disparity) before the bounded refinement.
    #[arg(long, default_value_t = 64)]
    pub steps: usize,
    /// Output folder (range.json, sse.csv).
    #[arg(long)]
    pub out: PathBuf,
}

/// Options of `lumetric integral rangemap`.
#[derive(Debug, Args)]
pub struct RangeMapArgs {
    /// The set.
    #[command(flatten)]
    pub set: SetArgs,
    /// Search interval MIN,MAX, metres.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub z_range: Vec<f64>,
    /// Smallest segment ranged, pixels.
    #[arg(long)]
    pub min_segment_px: Option<usize>,
    /// Watershed: Gaussian smoothing before the gradient, px (default 1; larger for noisy texture).
    #[arg(long)]
    pub smooth_px: Option<f64>,
    /// Watershed: h-minima depth as a fraction of the gradient's range (default 0.1; smaller gives more segments).
    #[arg(long)]
    pub h_fraction: Option<f64>,
    /// Watershed: most segments kept (default 256).
    #[arg(long)]
    pub max_segments: Option<usize>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// Options of `lumetric integral corrections`.
#[derive(Debug, Args)]
pub struct CorrectionsArgs {
    /// The set.
    #[command(flatten)]
    pub set: SetArgs,
    /// The target of known range in the reference view, X,Y,W,H pixels.
    #[arg(long, value_delimiter = ',')]
    pub target: Vec<usize>,
    /// Its known range, metres.
    #[arg(long)]
    pub range_m: f64,
    /// Largest correction searched, pixels.
    #[arg(long, default_value_t = 3.0)]
    pub search_px: f64,
    /// The corrected manifest to write (a new file; never the input).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `lumetric integral …`.
pub fn run(cmd: &IntegralCommand) -> Result<()> {
    match cmd {
        IntegralCommand::Reconstruct(a) => reconstruct_cmd(a),
        IntegralCommand::Range(a) => range_cmd(a),
        IntegralCommand::Rangemap(a) => rangemap_cmd(a),
        IntegralCommand::Corrections(a) => corrections_cmd(a),
    }
}

/// Loads a translation-only set, with the image paths the manifest names (if any).
fn load_set(a: &SetArgs) -> Result<(ElementalSet, Option<Vec<PathBuf>>)> {
    let p = &a.set;
    Ok(match a.preset {
        PresetArg::Manifest => {
            let (set, paths) = manifest::load_with_paths(p)?;
            (set, Some(paths))
        }
        PresetArg::HciRow => (presets::hci(p, HciViews::Row)?.set, None),
        PresetArg::HciColumn => (presets::hci(p, HciViews::Column)?.set, None),
        PresetArg::HciCross => (presets::hci(p, HciViews::Cross)?.set, None),
        PresetArg::Vcr => (presets::vcr(p)?, None),
        PresetArg::Aos => bail!(
            "{}: the AOS preset has tilted, posed views; only `integral reconstruct --preset aos --plane-z Z` supports it",
            p.display()
        ),
    })
}

fn recon_opts(a: &SetArgs) -> ReconstructOptions {
    ReconstructOptions { rounding: if a.integer_shifts { ShiftRounding::Integer } else { ShiftRounding::Bilinear } }
}

fn rect_arg(v: &[usize], flag: &str) -> Result<Rect> {
    match v {
        [x, y, w, h] => Ok(Rect::new(*x, *y, *w, *h)),
        _ => bail!("--{flag}: expected X,Y,W,H in pixels"),
    }
}

fn interval_arg(v: &[f64]) -> Result<(f64, f64)> {
    match v {
        [lo, hi] if lo.is_finite() && *lo > 0.0 && hi > lo && hi.is_finite() => Ok((*lo, *hi)),
        [lo, hi] => bail!("--z-range {lo},{hi}: expected 0 < MIN < MAX in metres (an interval that is not empty)"),
        _ => bail!("--z-range: expected MIN,MAX in metres"),
    }
}

fn write_recon(out: &Path, stem: &str, r: &lumetric::integral::Reconstruction) -> Result<()> {
    write_tiff_f32(&out.join(format!("{stem}.tiff")), &r.image)?;
    write_grey_png(&out.join(format!("{stem}.png")), &r.image)?;
    let overlap = r.overlap.map(|&c| f32::from(c));
    let opts =
        PreviewOptions { unit: "views".into(), title: Some("overlap O(x,y)".into()), ..PreviewOptions::default() };
    write_preview(&out.join(format!("{stem}_overlap.png")), &overlap, &opts)?;
    Ok(())
}

fn reconstruct_cmd(a: &ReconstructArgs) -> Result<()> {
    let out = prepare_out_dir(&a.out, &[a.set.set.as_path()])?;
    let opts = recon_opts(&a.set);
    if a.set.preset == PresetArg::Aos {
        let [first, last] = a.frames[..] else { bail!("--frames: expected FIRST,LAST") };
        if a.plane_z.is_empty() {
            bail!("--preset aos needs --plane-z Z (metres, the world plane z = Z to focus on)");
        }
        let set = presets::aos(&a.set.set, first..=last, a.fov_deg)?;
        let mut rows = Vec::new();
        for &z in &a.plane_z {
            let r = reconstruct_on_plane(&set, nalgebra::Vector3::new(0.0, 0.0, 1.0), z, &opts)?;
            let stem = format!("plane_z_{z:.2}");
            write_recon(&out, &stem, &r)?;
            rows.push(json!({"plane_z_m": z, "png": format!("{stem}.png"), "rms_contrast": rms_contrast(&r.image)}));
        }
        write_grey_png(&out.join("reference.png"), &set.images[set.reference])?;
        let report = json!({"frames": [first, last], "fov_deg": a.fov_deg, "planes": rows,
            "reference_rms_contrast": rms_contrast(&set.images[set.reference])});
        write_json(&out.join("reconstruct.json"), &report)?;
        println!("{} plane reconstructions of {} views in {}", a.plane_z.len(), set.images.len(), out.display());
        return Ok(());
    }
    let (set, _) = load_set(&a.set)?;
    let mut ranges = a.range_m.clone();
    if let Some(s) = &a.stack {
        let [lo, hi, n] = s[..] else { bail!("--stack: expected MIN,MAX,COUNT (metres, metres, a whole number)") };
        if !(lo > 0.0 && hi > lo && n >= 1.0 && n.fract() == 0.0) {
            bail!("--stack {lo},{hi},{n}: expected 0 < MIN < MAX and a whole COUNT ≥ 1");
        }
        let (d0, d1) = (set.disparity_per_m(hi), set.disparity_per_m(lo));
        let n = n as usize;
        ranges.extend((0..n).map(|i| {
            let t = if n == 1 { 0.5 } else { i as f64 / (n - 1) as f64 };
            set.range_from_disparity(d0 + t * (d1 - d0))
        }));
    }
    if ranges.is_empty() {
        bail!("give --range-m Z[,Z…] or --stack MIN,MAX,COUNT");
    }
    let t = Instant::now();
    let stack = reconstruct::focal_stack(&set, &ranges, &opts)?;
    let secs = t.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for (z, r) in ranges.iter().zip(&stack) {
        let stem = format!("recon_{z:.4}m");
        write_recon(&out, &stem, r)?;
        rows.push(json!({"range_m": z, "png": format!("{stem}.png"), "tiff": format!("{stem}.tiff"),
            "max_shift_px": (0..set.len()).map(|k| set.sample_offset_px(k, *z)[0].abs().max(set.sample_offset_px(k, *z)[1].abs())).fold(0.0, f64::max)}));
    }
    write_grey_png(&out.join("reference.png"), &set.images()[set.reference()])?;
    write_json(&out.join("reconstruct.json"), &json!({"views": set.len(), "ranges": rows, "seconds": secs}))?;
    println!("{} reconstructions of {} views in {:.3} s, written to {}", ranges.len(), set.len(), secs, out.display());
    Ok(())
}

fn rms_contrast(img: &Image<f32>) -> f64 {
    let v: Vec<f64> = img.as_slice().iter().filter(|x| x.is_finite()).map(|&x| f64::from(x)).collect();
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt() / mean.abs().max(1e-12)
}

fn estimate_json(e: &RangeEstimate) -> serde_json::Value {
    let (reliable, reason) = match &e.reliability {
        Reliability::Reliable => (true, None),
        Reliability::NoReliableRange { reason } => (false, Some(reason.clone())),
    };
    json!({
        "range_m": e.range_m, "disparity_px_per_m": e.disparity_per_m, "outermost_shift_px": e.shift_px,
        "sse_min": e.sse_min, "mlr_m": e.mlr_m, "sigma_range_m": e.sigma_range_m,
        "reliable": reliable, "reason": reason,
    })
}

fn range_cmd(a: &RangeArgs) -> Result<()> {
    let out = prepare_out_dir(&a.out, &[a.set.set.as_path()])?;
    let rect = rect_arg(&a.template, "template")?;
    let (lo, hi) = interval_arg(&a.z_range)?;
    let (set, _) = load_set(&a.set)?;
    let opts = RangeSearchOptions {
        z_min_m: lo,
        z_max_m: hi,
        coarse_steps: a.steps,
        rounding: recon_opts(&a.set).rounding,
        ..RangeSearchOptions::default()
    };
    let t = Instant::now();
    let e = range_search(&set, rect, &opts)?;
    let secs = t.elapsed().as_secs_f64();
    let mut csv = String::from("range_m,disparity_px_per_m,sse\n");
    for p in &e.curve {
        csv.push_str(&format!("{},{},{}\n", p.range_m, p.disparity_per_m, p.sse));
    }
    lumetric::io::write_atomic(&out.join("sse.csv"), |f| std::io::Write::write_all(f, csv.as_bytes()))?;
    let mut j = estimate_json(&e);
    j["template"] = json!([rect.x0, rect.y0, rect.width, rect.height]);
    j["seconds"] = json!(secs);
    write_json(&out.join("range.json"), &j)?;
    match &e.reliability {
        Reliability::Reliable => println!(
            "range {:.3} m (MLR {:.3} m{}) in {:.1} ms; range.json and sse.csv in {}",
            e.range_m,
            e.mlr_m,
            e.sigma_range_m.map_or(String::new(), |s| format!(", σ {s:.3} m")),
            secs * 1e3,
            out.display()
        ),
        Reliability::NoReliableRange { reason } => {
            println!(
                "no reliable range: {reason} (best {:.3} m); range.json and sse.csv in {}",
                e.range_m,
                out.display()
            )
        }
    }
    Ok(())
}

fn rangemap_cmd(a: &RangeMapArgs) -> Result<()> {
    let out = prepare_out_dir(&a.out, &[a.set.set.as_path()])?;
    let (lo, hi) = interval_arg(&a.z_range)?;
    let (set, _) = load_set(&a.set)?;
    let mut opts = RangeMapOptions::default();
    opts.search.z_min_m = lo;
    opts.search.z_max_m = hi;
    opts.search.rounding = recon_opts(&a.set).rounding;
    if let Some(v) = a.smooth_px {
        opts.watershed.smooth_sigma_px = v;
    }
    if let Some(v) = a.h_fraction {
        opts.watershed.h_fraction = v;
    }
    if let Some(v) = a.max_segments {
        opts.watershed.max_segments = v;
    }
    if let Some(m) = a.min_segment_px {
        opts.min_segment_px = m;
    }
    let t = Instant::now();
    let map = range_map(&set, &opts)?;
    let secs = t.elapsed().as_secs_f64();
    write_tiff_f32(&out.join("range_m.tiff"), &map.range_m)?;
    write_pfm(&out.join("range_m.pfm"), &map.range_m)?;
    let popts = PreviewOptions { unit: "m".into(), title: Some("range".into()), ..PreviewOptions::default() };
    write_preview(&out.join("range_map.png"), &map.range_m, &popts)?;
    write_segments_png(&out.join("segments.png"), &map.segments.labels)?;
    let cloud = range_map_points(&set, &map, None);
    write_cloud_ply(&out.join("rangemap.ply"), &cloud, PlyFormat::BinaryLittleEndian)?;
    write_grey_png(&out.join("reference.png"), &set.images()[set.reference()])?;
    let segs: Vec<serde_json::Value> = map
        .per_segment
        .iter()
        .map(|s| {
            json!({"label": s.label, "bbox": [s.bbox.x0, s.bbox.y0, s.bbox.width, s.bbox.height],
                "estimate": s.estimate.as_ref().map(estimate_json), "rejected": s.rejected})
        })
        .collect();
    let ranged = map.per_segment.iter().filter(|s| s.rejected.is_none()).count();
    write_json(
        &out.join("rangemap.json"),
        &json!({"segments": map.segments.count, "ranged": ranged, "seconds": secs, "per_segment": segs}),
    )?;
    println!(
        "{} segments, {} ranged, in {:.2} s; range_map.png, range_m.tiff/.pfm, segments.png, rangemap.ply in {}",
        map.segments.count,
        ranged,
        secs,
        out.display()
    );
    Ok(())
}

/// Writes segment labels as a PNG, each label a distinct colour (0 black).
fn write_segments_png(path: &Path, labels: &Image<u32>) -> Result<()> {
    // A fixed pseudo-random palette: neighbours get unrelated colours.
    let palette: Vec<[u8; 3]> = (0..256u32)
        .map(|i| {
            if i == 0 {
                [0, 0, 0]
            } else {
                let h = i.wrapping_mul(2_654_435_761);
                [(h >> 24) as u8 | 0x30, (h >> 16) as u8 | 0x30, (h >> 8) as u8 | 0x30]
            }
        })
        .collect();
    let l8 = labels.map(|&l| if l == 0 { 0u8 } else { (1 + (l - 1) % 255) as u8 });
    write_label_png(path, &l8, &palette)?;
    Ok(())
}

fn corrections_cmd(a: &CorrectionsArgs) -> Result<()> {
    if a.set.preset != PresetArg::Manifest {
        bail!("integral corrections writes a corrected manifest: give a manifest (--preset manifest)");
    }
    if a.out.exists() && a.out.canonicalize().ok() == a.set.set.canonicalize().ok() {
        bail!("{}: --out is the input manifest; write the corrected manifest to a new file", a.out.display());
    }
    let (mut set, paths) = load_set(&a.set)?;
    let paths = paths.context("the manifest's image paths")?;
    let rect = rect_arg(&a.target, "target")?;
    let opts = CorrectionOptions { search_px: a.search_px, ..CorrectionOptions::default() };
    let c = estimate_corrections(&set, rect, a.range_m, &opts)?;
    apply(&mut set, &c);
    let out_dir = a.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(out_dir).with_context(|| format!("{}: cannot create", out_dir.display()))?;
    let names: Vec<String> =
        paths.iter().map(|p| p.canonicalize().unwrap_or_else(|_| p.clone()).display().to_string()).collect();
    manifest::save(&set, &names, &a.out)?;
    for (v, r) in set.views().iter().zip(&c.residual) {
        println!("{}: Δ = ({:+.3}, {:+.3}) px, residual {:.4}", v.name, v.correction_px[0], v.correction_px[1], r);
    }
    println!("corrected manifest written to {}", a.out.display());
    Ok(())
}
