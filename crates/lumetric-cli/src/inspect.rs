//! Height measurement: `lumetric demo --phase`, `lumetric height`,
//! `lumetric calibrate sensitivity` and `lumetric measure`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use lumetric::codec::phase::PhaseMaps;
use lumetric::codec::AnyCodec;
use lumetric::image::Image;
use lumetric::io::preview::{write_preview, Colormap, PreviewOptions};
use lumetric::io::{read_tiff_f32, write_tiff_f32};
use lumetric::metrology::{
    calibrate_sensitivity, height_from_phase, intensity_noise, series_stats, sigma_phase_map, step_height, verdict,
    Estimator, HeightMap, Region, Sensitivity,
};
use serde_json::json;

use crate::decode::decode_folder;
use crate::util::{prepare_out_dir, step, write_json};

/// Writes a height map and its σ map as float TIFF (mm) and previews (µm).
fn write_height(out: &Path, map: &HeightMap) -> Result<()> {
    write_tiff_f32(&out.join("height.tiff"), &map.height_mm)?;
    write_tiff_f32(&out.join("sigma.tiff"), &map.sigma_mm)?;
    let um = |m: &Image<f32>| m.map(|&v| v * 1000.0);
    let h = PreviewOptions {
        unit: "um".into(),
        title: Some("height above the reference".into()),
        ..PreviewOptions::default()
    };
    write_preview(&out.join("height.png"), &um(&map.height_mm), &h)?;
    let s = PreviewOptions {
        unit: "um".into(),
        colormap: Colormap::Viridis,
        title: Some("sigma of each height".into()),
        ..PreviewOptions::default()
    };
    write_preview(&out.join("sigma.png"), &um(&map.sigma_mm), &s)?;
    Ok(())
}

/// Runs `lumetric demo --phase`.
pub fn phase_demo(args: &crate::demo::DemoArgs) -> Result<()> {
    let out = prepare_out_dir(&args.out, &[])?;
    let pb = step("linearising, calibrating dz/dphi and scanning the 315 um step");
    let cfg = lumetric_sim::qc::InspectionConfig {
        repeats: args.repeats.max(2),
        sim: lumetric_sim::SimOptions { seed: args.seed, ..lumetric_sim::SimOptions::default() },
        ..lumetric_sim::qc::InspectionConfig::default()
    };
    let run = lumetric_sim::qc::run_step_inspection(&cfg)?;
    pb.finish_and_clear();
    write_height(&out, &run.height)?;
    run.lut.save(&out.join("lut.toml"))?;
    let r = &run.report;
    let mut report = serde_json::to_value(r)?;
    report["files"] = json!(["height.tiff", "height.png", "sigma.tiff", "sigma.png", "lut.toml", "report.json"]);
    report["p1"] = json!(cfg.p1);
    report["p2"] = json!(cfg.p2);
    write_json(&out.join("report.json"), &report)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "lumetric demo --phase: inline inspection of a ceramic part with a {:.0} µm step (virtual QC rig)",
        r.true_step_um
    );
    println!(
        "  projector linearised over levels {}..{}; dz/dφ calibrated {:.1} µm/rad (design {:.1}); σ(I) {:.2} DN; I_pp {:.0}/{:.0} DN",
        r.perceivable_range.0,
        r.perceivable_range.1,
        r.sensitivity_um_per_rad,
        r.design_sensitivity_um_per_rad,
        r.sigma_i_dn,
        r.i_pp_dn.0,
        r.i_pp_dn.1
    );
    println!(
        "  one scan, pixel P2 − P1: σ̂ = {:.1} µm (seed's √3 estimator {:.1} µm), so ΔZ ± {:.1} µm at 3σ",
        r.sigma_step_um, r.sigma_step_seed_um, r.predicted_3sigma_um
    );
    println!("  {}", r.series.describe());
    println!(
        "  {:.1} % of the {} scans within ±3σ̂ of the truth; unwrapping errors {:.4} %; 3σ < 1 µm from {} px regions",
        100.0 * r.within_3sigma_fraction,
        r.repeats,
        100.0 * r.unwrap_error_fraction,
        r.side_for_1um_px.map_or("no".to_string(), |s| format!("{s}×{s}"))
    );
    println!("  {:.1} s; height map, σ map and report.json in {}", r.elapsed_s, out.display());
    Ok(())
}

/// Options of `lumetric height`.
#[derive(Debug, Args)]
pub struct HeightArgs {
    /// Phase capture of the object (a folder with capture.toml).
    pub object: PathBuf,
    /// Phase capture of the flat reference.
    #[arg(long)]
    pub reference: PathBuf,
    /// Height sensitivity dz/dφ, µm/rad, signed (one value, for telecentric optics).
    #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["sensitivity_map", "sensitivity_fit"])]
    pub sensitivity_um_per_rad: Option<f64>,
    /// The sensitivity.json of `lumetric calibrate sensitivity`: its pooled global dz/dφ.
    #[arg(long, conflicts_with = "sensitivity_map")]
    pub sensitivity_fit: Option<PathBuf>,
    /// Per-pixel dz/dφ map in mm/rad (float TIFF from `lumetric calibrate sensitivity`).
    #[arg(long)]
    pub sensitivity_map: Option<PathBuf>,
    /// Camera noise σ(I), grey levels (see `--noise-frames` to measure it).
    #[arg(long, default_value_t = 1.0)]
    pub sigma_i: f64,
    /// Folder of repeated frames of the static scene to measure σ(I) from (overrides --sigma-i).
    #[arg(long)]
    pub noise_frames: Option<PathBuf>,
    /// Use the seed's regression σ̂ = √3·σ_I/I_pp instead of the exact N-step propagation.
    #[arg(long)]
    pub seed_estimator: bool,
    /// Take the reference phase as noiseless (it is the mean of many scans, as in
    /// the seed); by default its own σ_φ is added in quadrature.
    #[arg(long)]
    pub reference_noiseless: bool,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

fn phase_of(dir: &Path) -> Result<(PhaseMaps, u32)> {
    let d = decode_folder(dir, None, false, (None, None, None, None))?;
    match (d.phase, d.codec) {
        (Some(m), AnyCodec::Phase(c)) => Ok((m, c.steps())),
        _ => bail!("{}: not a phase capture (capture.toml codec.name must be \"phase\")", dir.display()),
    }
}

/// Runs `lumetric height`.
pub fn height(args: &HeightArgs) -> Result<()> {
    let (obj, steps) = phase_of(&args.object)?;
    let (reference, _) = phase_of(&args.reference)?;
    let sensitivity = match (&args.sensitivity_um_per_rad, &args.sensitivity_map, &args.sensitivity_fit) {
        (Some(s), None, None) => Sensitivity::Global(s / 1000.0),
        (None, Some(p), None) => Sensitivity::PerPixel(read_tiff_f32(p)?),
        (None, None, Some(p)) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
            let slope = v["global_slope_mm_per_rad"]
                .as_f64()
                .with_context(|| format!("{}: no global_slope_mm_per_rad, expected the file `lumetric calibrate sensitivity` writes", p.display()))?;
            Sensitivity::Global(slope)
        }
        _ => bail!("pass one of --sensitivity-um-per-rad, --sensitivity-fit or --sensitivity-map (from `lumetric calibrate sensitivity`)"),
    };
    let sigma_i = match &args.noise_frames {
        Some(dir) => {
            let names = lumetric::io::capture::list_images(dir)?;
            let frames: Vec<Image<f32>> = names
                .iter()
                .map(|n| lumetric::io::read_frame(&dir.join(n)).map(|f| f.to_f32()))
                .collect::<Result<_, _>>()?;
            intensity_noise(&frames).with_context(|| format!("{}", dir.display()))?.sigma_dn
        }
        None => args.sigma_i,
    };
    let estimator = if args.seed_estimator { Estimator::Seed } else { Estimator::Exact };
    let top = obj.modulation.last().context("no modulation map")?;
    let mut sphi = sigma_phase_map(top, steps, sigma_i, 1.0, estimator);
    if !args.reference_noiseless {
        let rtop = reference.modulation.last().context("no reference modulation map")?;
        let rphi = sigma_phase_map(rtop, steps, sigma_i, 1.0, estimator);
        sphi = lumetric::metrology::combine_sigma(&sphi, &rphi)?;
    }
    let map = height_from_phase(&obj.unwrapped, &reference.unwrapped, &sensitivity, Some(&sphi))?;
    let out = prepare_out_dir(&args.out, &[&args.object, &args.reference])?;
    write_height(&out, &map)?;
    let summary = json!({
        "object": args.object.display().to_string(),
        "reference": args.reference.display().to_string(),
        "sigma_i_dn": sigma_i,
        "estimator": if args.seed_estimator { "seed" } else { "exact" },
        "description": map.describe(),
    });
    write_json(&out.join("height.json"), &summary)?;
    println!("{}; height.tiff, sigma.tiff and previews in {}", map.describe(), out.display());
    Ok(())
}

/// Options of `lumetric calibrate sensitivity`.
#[derive(Debug, Args)]
pub struct SensitivityArgs {
    /// Phase captures of the flat reference at the z-stage heights, in order.
    #[arg(required = true, num_args = 2..)]
    pub captures: Vec<PathBuf>,
    /// The z-stage heights, mm, one per capture (comma-separated).
    #[arg(long, value_delimiter = ',', required = true)]
    pub heights_mm: Vec<f64>,
    /// Output folder: sensitivity.json, sensitivity.tiff (mm/rad) and residual.tiff (mm).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `lumetric calibrate sensitivity`.
pub fn sensitivity(args: &SensitivityArgs) -> Result<()> {
    if args.captures.len() != args.heights_mm.len() {
        bail!(
            "{} captures but {} --heights-mm values, expected one height per capture",
            args.captures.len(),
            args.heights_mm.len()
        );
    }
    let phases: Vec<Image<f32>> =
        args.captures.iter().map(|c| phase_of(c).map(|p| p.0.unwrapped)).collect::<Result<_>>()?;
    let fit = calibrate_sensitivity(&phases, &args.heights_mm)?;
    let inputs: Vec<&Path> = args.captures.iter().map(PathBuf::as_path).collect();
    let out = prepare_out_dir(&args.out, &inputs)?;
    write_tiff_f32(&out.join("sensitivity.tiff"), &fit.slope_mm_per_rad)?;
    write_tiff_f32(&out.join("residual.tiff"), &fit.residual_rms_mm)?;
    let opts = PreviewOptions { unit: "um/rad".into(), title: Some("dz/dphi".into()), ..PreviewOptions::default() };
    write_preview(&out.join("sensitivity.png"), &fit.slope_mm_per_rad.map(|&v| v * 1000.0), &opts)?;
    let mut j = serde_json::to_value(&fit)?;
    j["description"] = json!(fit.describe());
    write_json(&out.join("sensitivity.json"), &j)?;
    println!("{}; sensitivity.tiff and sensitivity.json in {}", fit.describe(), out.display());
    Ok(())
}

/// Options of `lumetric measure`.
#[derive(Debug, Args)]
pub struct MeasureArgs {
    /// Folders written by `lumetric height` (height.tiff, sigma.tiff); several make a series.
    #[arg(required = true)]
    pub heights: Vec<PathBuf>,
    /// Region A: `x,y` (a pixel) or `x,y,w,h` (a rectangle), camera pixels.
    #[arg(long, value_delimiter = ',')]
    pub a: Vec<usize>,
    /// Region B, as region A; the result is B − A.
    #[arg(long, value_delimiter = ',')]
    pub b: Vec<usize>,
    /// Confidence factor of the interval k·σ.
    #[arg(long, default_value_t = 3.0)]
    pub k: f64,
    /// Nominal step, µm, for a pass/fail verdict (with --tolerance-um).
    #[arg(long, requires = "tolerance_um")]
    pub nominal_um: Option<f64>,
    /// Tolerance ± around the nominal, µm.
    #[arg(long, requires = "nominal_um")]
    pub tolerance_um: Option<f64>,
    /// Reference value of the step, µm, for the series' systematic offset.
    #[arg(long)]
    pub reference_um: Option<f64>,
    /// Print JSON instead of the paragraph.
    #[arg(long)]
    pub json: bool,
}

fn region(v: &[usize], name: &str) -> Result<Region> {
    match v {
        [x, y] => Ok(Region::Pixel { x: *x, y: *y }),
        [x, y, w, h] => Ok(Region::Rect { x: *x, y: *y, w: *w, h: *h }),
        _ => bail!("--{name} {v:?}: expected x,y (a pixel) or x,y,w,h (a rectangle)"),
    }
}

/// Runs `lumetric measure`.
pub fn measure(args: &MeasureArgs) -> Result<()> {
    let (a, b) = (region(&args.a, "a")?, region(&args.b, "b")?);
    let mut results = Vec::new();
    for dir in &args.heights {
        let map = HeightMap {
            height_mm: read_tiff_f32(&dir.join("height.tiff"))?,
            sigma_mm: read_tiff_f32(&dir.join("sigma.tiff"))?,
        };
        let m = step_height(&map, &a, &b, args.k).with_context(|| format!("{}", dir.display()))?;
        results.push(m);
    }
    let mut out = json!({ "measurements": results });
    let mut text = Vec::new();
    if let [m] = results.as_slice() {
        text.push(m.describe());
    }
    if let (Some(n), Some(t)) = (args.nominal_um, args.tolerance_um) {
        let v: Vec<_> = results.iter().map(|m| verdict(m, n / 1000.0, t / 1000.0)).collect::<Result<_, _>>()?;
        text.extend(v.iter().map(|x| x.describe()));
        out["verdicts"] = json!(v);
    }
    if results.len() >= 2 {
        let values: Vec<f64> = results.iter().map(|m| m.delta_mm).collect();
        let predicted = results.iter().map(|m| m.sigma_mm).sum::<f64>() / results.len() as f64;
        let s = series_stats(&values, predicted, args.reference_um.map(|r| r / 1000.0))?;
        text.push(s.describe());
        out["series"] = json!(s);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{}", text.join("\n"));
    }
    Ok(())
}
