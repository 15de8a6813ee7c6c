//! Phase shifting on the virtual rig: temporal unwrapping against ground truth,
//! and the noise at which a ladder starts to fail.

use lumetric::codec::phase::{exponential_ladder, PhaseCode};
use lumetric::codec::{Axis, Codec, Status};
use lumetric::hw::scan;
use lumetric_sim::{SimOptions, VirtualRig};

struct Score {
    valid_lit: usize,
    lit: usize,
    wrong_order: usize,
    false_valid: usize,
    unlit: usize,
    rms_px: f64,
    sigma_phase_rad: f64,
}

/// Scans `rig` with `codec` and compares the decoded column with the truth.
fn score(rig: &mut VirtualRig, codec: &PhaseCode) -> Score {
    let mut codec = codec.clone();
    codec.keep_all_frequencies = true;
    let codec = &codec;
    let frames = scan(rig, &codec.patterns()).expect("scan");
    let maps = codec.decode_phase(&frames, &codec.frames()).expect("decode");
    let corr = codec.correspondence(&maps);
    let truth = rig.ground_truth();
    let px = corr.proj_x.as_ref().expect("columns");
    let top = *codec.ladder().last().expect("ladder");
    let period_px = f64::from(codec.axis_size()) / f64::from(top);
    let (mut s, mut sum2, mut n2) = (
        Score { valid_lit: 0, lit: 0, wrong_order: 0, false_valid: 0, unlit: 0, rms_px: 0.0, sigma_phase_rad: 0.0 },
        0f64,
        0usize,
    );
    let (w, h) = px.size();
    let tx = truth.proj_x.as_slice();
    // Interior pixels: lit, with lit 4-neighbours whose true columns are continuous.
    // Pixels on a depth edge see two surfaces at once; they are scored apart.
    let interior = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && x + 1 < w && y + 1 < h && {
            [i - 1, i + 1, i - w, i + w].iter().all(|&j| truth.lit.as_slice()[j] && (tx[j] - tx[i]).abs() < 3.0)
        }
    };
    let mut phase_errors = Vec::new();
    for i in 0..px.len() {
        let lit = truth.lit.as_slice()[i];
        let valid = corr.status.as_slice()[i] == Status::Valid as u8;
        if !lit {
            s.unlit += 1;
            s.false_valid += usize::from(valid);
            continue;
        }
        if !interior(i) {
            continue;
        }
        s.lit += 1;
        // The phase noise of the top fringe count, from its wrapped phase, where the
        // modulation is usable (whether or not the unwrapping agreed).
        let t = f64::from(truth.proj_x.as_slice()[i]);
        let want = lumetric::codec::phase::projector_phase(t, codec.axis_size(), top);
        let got = f64::from(maps.wrapped.last().expect("top").as_slice()[i]);
        let d = (got - want).sin().atan2((got - want).cos());
        phase_errors.push(d.abs());
        if !valid {
            continue;
        }
        s.valid_lit += 1;
        let e = f64::from(px.as_slice()[i]) - t;
        if e.abs() > period_px / 2.0 {
            s.wrong_order += 1;
        } else {
            sum2 += e * e;
            n2 += 1;
        }
    }
    s.rms_px = (sum2 / n2.max(1) as f64).sqrt();
    // Robust σ of the phase error: 1.4826 × the median absolute error.
    phase_errors.sort_by(f64::total_cmp);
    s.sigma_phase_rad = 1.4826 * phase_errors.get(phase_errors.len() / 2).copied().unwrap_or(f64::NAN);
    s
}

#[test]
fn default_noise_unwraps_every_valid_pixel_up_to_64_periods() {
    let mut rig = lumetric_sim::scenes::demo_rig().expect("rig");
    let codec = PhaseCode::new(1024, 768, Axis::X, 3, exponential_ladder(64).expect("ladder")).expect("codec");
    let s = score(&mut rig, &codec);
    eprintln!(
        "ladder 1..64, default noise: {} of {} interior lit pixels valid, {} wrong fringe orders, RMS column error {:.4} px, σ_φ {:.4} rad, false valid {}/{}",
        s.valid_lit, s.lit, s.wrong_order, s.rms_px, s.sigma_phase_rad, s.false_valid, s.unlit
    );
    assert_eq!(s.wrong_order, 0, "every valid pixel must be unwrapped to the right fringe order");
    assert!(s.valid_lit as f64 > 0.95 * s.lit as f64, "completeness {}/{}", s.valid_lit, s.lit);
    assert!(s.false_valid as f64 <= 0.001 * s.unlit as f64, "false valid {}/{}", s.false_valid, s.unlit);
    // Gamma 2.2 without a LUT distorts the sinusoids: a systematic error of ~0.2 rad
    // (~0.5 px at 16 px per period). The linearisation tests remove it.
    assert!(s.rms_px < 1.0, "RMS {} px", s.rms_px);

    // With a linear projector the column is sub-pixel.
    rig.set_options(SimOptions { gamma: 1.0, ..SimOptions::default() }).expect("options");
    let lin = score(&mut rig, &codec);
    eprintln!(
        "linear projector: RMS column error {:.4} px, σ_φ {:.4} rad, wrong orders {}",
        lin.rms_px, lin.sigma_phase_rad, lin.wrong_order
    );
    assert_eq!(lin.wrong_order, 0);
    assert!(lin.rms_px < 0.1, "sub-pixel accuracy: RMS {} px", lin.rms_px);
}

/// Raises the camera noise until each ladder mis-orders 0.1 % of lit pixels; the
/// unwrapping check is disabled so that raw TPU reliability is measured. The
/// projector is linear (gamma 1) here so that the phase error is the noise alone:
/// gamma 2.2 without a LUT adds a systematic error (see the linearisation tests).
#[test]
fn forward_exponential_ladder_outlasts_a_short_ladder_in_noise() {
    let mut rig = lumetric_sim::scenes::demo_rig().expect("rig");
    let ladders = [exponential_ladder(64).expect("ladder"), vec![1, 8, 64]];
    let noise = [1.0, 2.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0];
    let mut onset = [f64::NAN; 2];
    eprintln!("| read noise DN | ladder | σ_φ top (rad) | wrong fringe order (% of lit) |");
    eprintln!("|---:|---|---:|---:|");
    for &read in &noise {
        rig.set_options(SimOptions { read_noise_dn: read, gamma: 1.0, ..SimOptions::default() }).expect("options");
        for (li, ladder) in ladders.iter().enumerate() {
            let mut codec = PhaseCode::new(1024, 768, Axis::X, 3, ladder.clone()).expect("codec");
            codec.thresholds.max_unwrap_residual_rad = std::f32::consts::PI;
            let s = score(&mut rig, &codec);
            let frac = s.wrong_order as f64 / s.lit as f64;
            eprintln!("| {read} | {ladder:?} | {:.4} | {:.4} |", s.sigma_phase_rad, 100.0 * frac);
            if onset[li].is_nan() && frac >= 0.001 {
                onset[li] = s.sigma_phase_rad;
            }
        }
    }
    eprintln!(
        "σ_φ at which 0.1 % of lit pixels are mis-ordered: 1..64 {:.4} rad, [1, 8, 64] {:.4} rad",
        onset[0], onset[1]
    );
    assert!(onset[1].is_finite(), "the short ladder should fail within the sweep");
    assert!(onset[0].is_nan() || onset[0] > onset[1], "exponential onset {} vs short {}", onset[0], onset[1]);
}

/// The phase correspondence goes through the same triangulation as Gray code,
/// and beats Gray code's column quantisation by far.
#[test]
fn phase_correspondence_triangulates_below_the_gray_quantisation() {
    use lumetric::geom::triangulate::{triangulate, Method, TriangulateOptions};
    let mut rig = lumetric_sim::scenes::demo_rig_with(SimOptions { gamma: 1.0, ..SimOptions::default() }).expect("rig");
    let codec = PhaseCode::new(1024, 768, Axis::X, 3, exponential_ladder(64).expect("ladder")).expect("codec");
    let frames = scan(&mut rig, &codec.patterns()).expect("scan");
    let corr = codec.decode(&frames, &codec.frames()).expect("decode");
    let calib = lumetric_sim::eval::true_rig(&rig);
    let opts = TriangulateOptions { method: Method::Column, ..TriangulateOptions::default() };
    let points = triangulate(&corr, &calib, &opts).expect("triangulate");
    let truth = rig.ground_truth();
    let mut errs: Vec<f64> = Vec::new();
    for (i, p) in points.points.as_slice().iter().enumerate() {
        if p[0].is_finite() && truth.lit.as_slice()[i] {
            let t = truth.points.as_slice()[i];
            errs.push((0..3).map(|k| f64::from(p[k] - t[k]).powi(2)).sum::<f64>().sqrt());
        }
    }
    errs.sort_by(f64::total_cmp);
    let median = errs[errs.len() / 2];
    eprintln!(
        "phase triangulation: {} points, median error {median:.4} mm (Gray quantisation RMS ≈ 0.97 mm)",
        errs.len()
    );
    assert!(errs.len() > 1_000_000);
    // 0.06 px of column noise at ~3 mm of depth per column: ~0.13 mm.
    assert!(median < 0.25, "median point error {median} mm");
}
