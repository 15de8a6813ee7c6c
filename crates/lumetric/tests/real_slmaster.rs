//! Real captures: `slmaster-mono-sinus-cgc` (SLMaster's monocular set: a plaster
//! relief seen by a 1280×1024 camera under a 1920×1080 DLP; 12-step phase of 32
//! periods of 60 px, then 5 Gray bits and the complementary bit).
//!
//! The data lives in `../shared/data` beside the repository (see
//! `SOURCES-structured-light.md` §2); without it these tests print why and pass.
//! There is no ground truth: the checks are self-consistency (3-step against
//! 12-step phase, continuity of the fringe orders) and a plausible depth.

use std::path::PathBuf;

use lumetric::codec::sinus_cgc::{SinusCgc, SinusCgcMaps};
use lumetric::codec::{FrameKind, Status};
use lumetric::frames::FrameStack;
use lumetric::geom::rig::Rig;
use lumetric::geom::triangulate::{point_cloud, triangulate, Method, PointMap, TriangulateOptions};
use lumetric::io::ply::{read_ply, write_cloud_ply, PlyFormat};
use lumetric::io::{read_frames, ColorPolicy};

fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/slmaster-mono-sinus-cgc/data/monocularCamera"
    ));
    if d.join("L").is_dir() && d.join("caliInfo.yml").is_file() {
        Some(d)
    } else {
        eprintln!("skipping: {} (L/0..17.bmp and caliInfo.yml) is absent", d.display());
        None
    }
}

/// The 18 frames in natural order (0.bmp … 17.bmp) and their kinds.
fn load(dir: &std::path::Path) -> (FrameStack, Vec<FrameKind>) {
    let files: Vec<PathBuf> = (0..18).map(|i| dir.join("L").join(format!("{i}.bmp"))).collect();
    let frames = read_frames(&files, ColorPolicy::Strict).expect("frames load");
    assert_eq!(frames.size(), (1280, 1024));
    (frames, SinusCgc::slmaster().layout_kinds())
}

fn valid(maps: &SinusCgcMaps, i: usize) -> bool {
    maps.status.as_slice()[i] == Status::Valid as u8
}

fn wrap(d: f32) -> f32 {
    d.sin().atan2(d.cos())
}

fn percentile(sorted: &[f32], q: f64) -> f32 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Sorted camera-frame z of the valid points.
fn sorted_z(points: &PointMap) -> Vec<f32> {
    let mut z: Vec<f32> = points.points.as_slice().iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
    z.sort_by(f32::total_cmp);
    z
}

#[test]
fn real_slmaster_hybrid_decode_triangulates_the_relief() {
    let Some(dir) = data_dir() else { return };
    let (frames, kinds) = load(&dir);
    let codec = SinusCgc::slmaster();
    let maps = codec.decode_maps(&frames, &kinds).expect("12-step decode");
    let sub = codec.clone().with_phase_subset(&[0, 4, 8]).unwrap().decode_maps(&frames, &kinds).expect("3-step");
    let (w, h) = maps.status.size();
    let n = w * h;
    let counts = codec.correspondence(&maps).status_counts();
    let n_valid = counts[0];
    println!(
        "statuses: {}",
        Status::ALL.iter().zip(counts).map(|(s, c)| format!("{} {c}", s.name())).collect::<Vec<_>>().join(", ")
    );
    assert!(n_valid > n / 10, "only {n_valid} of {n} pixels valid");

    // 3-step subset against 12 steps: RMS wrapped difference on pixels valid in both.
    let (mut ss, mut m) = (0f64, 0usize);
    for i in 0..n {
        if valid(&maps, i) && valid(&sub, i) {
            let d = wrap(maps.wrapped.as_slice()[i] - sub.wrapped.as_slice()[i]);
            ss += f64::from(d) * f64::from(d);
            m += 1;
        }
    }
    let rms = (ss / m as f64).sqrt();
    println!("3-step vs 12-step wrapped phase: RMS {rms:.4} rad over {m} pixels");
    assert!(rms < 0.1, "RMS {rms} rad");

    // Sign and scale: along the longest valid run of row 512, x_p rises
    // (SOURCES' spot check: from 557 to 1115, about 1.47 projector px per camera px).
    let row = 512;
    let (mut best, mut start) = ((0, 0), None);
    for x in 0..=w {
        let ok = x < w && valid(&maps, row * w + x);
        match (ok, start) {
            (true, None) => start = Some(x),
            (false, Some(s)) => {
                if x - s > best.1 - best.0 {
                    best = (s, x);
                }
                start = None;
            }
            _ => {}
        }
    }
    let (x0, x1) = (best.0, best.1 - 1);
    let (a, b) = (maps.coord[(x0, row)], maps.coord[(x1, row)]);
    let slope = (b - a) / (x1 - x0) as f32;
    println!(
        "row {row}: longest valid run x {x0}..={x1}, x_p from {a:.1} to {b:.1} ({slope:.3} projector px per camera px)"
    );
    assert!(x1 - x0 > 200 && (1.2..1.8).contains(&slope), "run {x0}..{x1}, slope {slope}");
    let rising = (x0..x1).filter(|&x| maps.coord[(x + 1, row)] > maps.coord[(x, row)]).count();
    assert!(rising as f64 > 0.95 * (x1 - x0) as f64, "x_p rises at {rising} of {} steps", x1 - x0);

    // Fringe-order jumps: a valid pixel whose x_p differs from a valid right or
    // lower neighbour by more than half a period.
    let px = maps.coord.as_slice();
    let half = codec.period_px() as f32 / 2.0;
    let mut jumps = 0usize;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !valid(&maps, i) {
                continue;
            }
            let jump = |j: usize| valid(&maps, j) && (px[i] - px[j]).abs() > half;
            if (x + 1 < w && jump(i + 1)) || (y + 1 < h && jump(i + w)) {
                jumps += 1;
            }
        }
    }
    let frac = jumps as f64 / n_valid as f64;
    println!("fringe-order jumps: {jumps} of {n_valid} valid pixels ({:.4} %)", 100.0 * frac);
    assert!(frac < 1e-3, "{jumps} jumps");

    // The check bites: with the order from the 5 period bits alone (K = K1, no
    // complementary bit), the blurred period edges give many jumps.
    let gray: Vec<_> = (12..17).map(|i| frames.frame_f32(i).unwrap()).collect();
    let naive: Vec<f32> = (0..n)
        .map(|i| {
            let a = maps.offset.as_slice()[i];
            let code = gray.iter().fold(0u32, |c, g| (c << 1) | u32::from(g.as_slice()[i] > a));
            let k1 = lumetric::codec::gray::gray_decode(code) as f32;
            (maps.wrapped.as_slice()[i] + std::f32::consts::PI) / std::f32::consts::TAU * 60.0 + 60.0 * k1
        })
        .collect();
    let naive_jumps = (0..n)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            let jump = |j: usize| valid(&maps, j) && (naive[i] - naive[j]).abs() > half;
            valid(&maps, i) && ((x + 1 < w && jump(i + 1)) || (y + 1 < h && jump(i + w)))
        })
        .count();
    println!(
        "with K = K1 only: {naive_jumps} jumps ({:.3} % of valid pixels)",
        100.0 * naive_jumps as f64 / n_valid as f64
    );
    assert!(naive_jumps > 10 * jumps.max(1), "{naive_jumps} naive jumps");

    // Triangulation with the set's own calibration (camera ray ∩ projector column plane).
    let rig = Rig::load_with(&dir.join("caliInfo.yml"), Some((1920, 1080))).expect("caliInfo.yml loads");
    let corr = codec.correspondence(&maps);
    let opts = TriangulateOptions { method: Method::Column, ..TriangulateOptions::default() };
    let points = triangulate(&corr, &rig, &opts).expect("triangulates");
    let z = sorted_z(&points);
    let (p1, p50, p99) = (percentile(&z, 0.01), percentile(&z, 0.5), percentile(&z, 0.99));
    let inside = z.iter().filter(|&&v| (650.0..=850.0).contains(&v)).count();
    println!(
        "z over {} points: p1 {p1:.1} mm, median {p50:.1} mm, p99 {p99:.1} mm; {:.2} % in 650..850 mm",
        z.len(),
        100.0 * inside as f64 / z.len() as f64
    );
    assert!((650.0..=850.0).contains(&p50), "median z {p50}");
    assert!(inside as f64 >= 0.95 * z.len() as f64, "{inside} of {} in 650..850 mm", z.len());

    // SLMaster triangulates without undistortion; lumetric undistorts both devices.
    let mut raw = rig;
    raw.camera.distortion = Default::default();
    raw.projector.distortion = Default::default();
    let z_raw = sorted_z(&triangulate(&corr, &raw, &opts).expect("triangulates without distortion"));
    let p50_raw = percentile(&z_raw, 0.5);
    println!("median z without undistortion (as SLMaster): {p50_raw:.1} mm ({:+.2} mm)", p50_raw - p50);

    // The cloud as PLY, read back.
    let cloud = point_cloud(&points, &corr);
    assert_eq!(cloud.len(), z.len());
    let tmp = tempfile::tempdir().expect("temp dir");
    let ply = tmp.path().join("slmaster_relief.ply");
    write_cloud_ply(&ply, &cloud, PlyFormat::BinaryLittleEndian).expect("PLY written");
    let back = read_ply(&ply).expect("PLY reads");
    println!("PLY: {} points, {} bytes", back.points.len(), std::fs::metadata(&ply).map_or(0, |m| m.len()));
    assert_eq!(back.points.len(), cloud.len());
    assert_eq!(back.points[cloud.len() / 2], cloud.points[cloud.len() / 2]);
}
