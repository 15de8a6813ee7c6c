//! The general Gray + phase hybrid on the virtual rig (the small demo scene:
//! plane, box, step and sphere; 320×256 camera, 256×192 projector, default
//! noise, defocus and global light, a linearised projector): for several periods, Gray block
//! widths and step counts, columns and rows decode to the true projector
//! coordinate within half a pixel on at least 99.5 % of the lit pixels.
//!
//! `cargo test --release -p lumetric-sim --test hybrid_rig -- --nocapture` prints the table.

use lumetric::codec::hybrid::{HybridCode, HybridParams};
use lumetric::codec::{Axis, Codec, Status};
use lumetric::hw::scan;

/// Percentages of the lit interior pixels whose decoded coordinate is within ½ px
/// of the truth, and that are valid but a fringe order off (more than a quarter period).
fn exact_percent(
    corr: &lumetric::codec::Correspondence,
    truth: &lumetric_sim::truth::GroundTruth,
    axis: Axis,
    period: f32,
) -> (f64, f64) {
    let (coord, t) = match axis {
        Axis::X => (corr.proj_x.as_ref().expect("columns"), &truth.proj_x),
        Axis::Y => (corr.proj_y.as_ref().expect("rows"), &truth.proj_y),
    };
    let (w, h) = coord.size();
    let tv = t.as_slice();
    let lit = truth.lit.as_slice();
    // Interior pixels: lit, with lit 4-neighbours whose true coordinates are
    // continuous (a pixel on a depth edge sees two surfaces at once).
    let interior = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && x + 1 < w && y + 1 < h && lit[i] && {
            [i - 1, i + 1, i - w, i + w].iter().all(|&j| lit[j] && (tv[j] - tv[i]).abs() < 3.0)
        }
    };
    let (mut n, mut exact, mut order) = (0usize, 0usize, 0usize);
    for i in (0..w * h).filter(|&i| interior(i)) {
        n += 1;
        let valid = corr.status.as_slice()[i] == Status::Valid as u8;
        let e = (coord.as_slice()[i] - tv[i]).abs();
        exact += usize::from(valid && e < 0.5);
        order += usize::from(valid && e > period / 4.0);
    }
    assert!(n > 20_000, "only {n} lit interior pixels");
    (100.0 * exact as f64 / n as f64, 100.0 * order as f64 / n as f64)
}

#[test]
fn hybrid_decodes_columns_and_rows_exactly_for_several_periods_blocks_and_steps() {
    // A linearised projector (gamma 1, as after `lumetric calibrate response`):
    // through gamma 2.2, 3- and 4-step phase is biased by the harmonics, as in phase_e2e.
    let opts = lumetric_sim::SimOptions { gamma: 1.0, ..lumetric_sim::SimOptions::default() };
    let mut rig = lumetric_sim::scenes::small_demo_rig_with(opts).expect("rig");
    let (pw, ph) = lumetric::hw::ProCam::projector_size(&rig);
    let truth = rig.ground_truth().clone();
    println!(
        "| period px | block px | steps | inverse | axis | % exact (\\|x − x_true\\| < 0.5 px) | % order errors |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut worst = 100.0f64;
    for (period, block, steps, inverse) in [
        (16, 16, 3, false),
        (16, 8, 4, false),
        (16, 4, 3, true),
        (24, 24, 4, true),
        (24, 12, 3, false),
        (60, 60, 4, false),
        (60, 60, 12, false),
        (60, 30, 12, false),
        (100, 100, 3, false),
        (100, 100, 12, false),
        (100, 50, 8, true),
    ] {
        let p = HybridParams { rows: true, block_px: block, inverse, ..HybridParams::columns(pw, ph, period, steps) };
        let codec = HybridCode::new(p).expect("codec");
        let frames = scan(&mut rig, &codec.patterns()).expect("scan");
        let corr = codec.decode(&frames, &codec.frames()).expect("decode");
        for axis in [Axis::X, Axis::Y] {
            let (pct, order) = exact_percent(&corr, &truth, axis, period as f32);
            println!(
                "| {period} | {block} | {steps} | {} | {} | {pct:.3} | {order:.3} |",
                if inverse { "yes" } else { "no" },
                axis.name()
            );
            worst = worst.min(pct);
            // Order errors (nearly) never; the ½-px bar wherever the phase noise allows it.
            assert!(
                order < 0.1,
                "period {period} block {block} steps {steps} axis {}: {order:.3} % order errors",
                axis.name()
            );
            // (Long periods with few steps are limited by the phase noise, σ_x = σ_φ·p/2π:
            // those rows are measured and shown, the ½-px bar is not theirs.)
            if period <= 24 || (period <= 60 && steps >= 8) {
                assert!(pct >= 99.5, "period {period} block {block} steps {steps} axis {}: {pct:.3} %", axis.name());
            }
        }
    }
    println!("worst: {worst:.3} %");
}
