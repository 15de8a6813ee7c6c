//! The full-resolution demo rig: coverage, shadows, and a 42-frame scan.

use lumetric::hw::{scan, ProCam};
use lumetric::Image;
use lumetric_sim::scenes::demo_rig;
use lumetric_sim::Visibility;

/// Column (or row) bit `k` as black/white stripes.
fn stripes(w: usize, h: usize, k: u32, rows: bool, invert: bool) -> Image<u8> {
    Image::from_fn(w, h, |x, y| {
        let c = if rows { y } else { x };
        let on = ((c >> k) & 1 == 1) != invert;
        if on {
            255
        } else {
            0
        }
    })
}

#[test]
fn demo_rig_renders_42_frames_that_encode_the_true_projector_coordinates() {
    let mut rig = demo_rig().unwrap();
    let gt = rig.ground_truth().clone();
    let n = gt.lit.len();
    assert_eq!(rig.camera_size(), (1280, 1024));
    assert_eq!(rig.projector_size(), (1024, 768));
    assert!(gt.lit_count() > n * 8 / 10, "lit {} of {n}", gt.lit_count());
    let shadowed = gt.count(Visibility::Shadowed);
    assert!(shadowed > 2000, "only {shadowed} shadowed pixels");

    // 10 column bits and 10 row bits, each with its inverse, plus white and black: 42 frames.
    let (pw, ph) = (1024, 768);
    let mut patterns = vec![Image::new(pw, ph, 255u8), Image::new(pw, ph, 0u8)];
    for rows in [false, true] {
        for k in 0..10 {
            patterns.push(stripes(pw, ph, k, rows, false));
            patterns.push(stripes(pw, ph, k, rows, true));
        }
    }
    assert_eq!(patterns.len(), 42);
    let stack = scan(&mut rig, &patterns).unwrap();
    assert_eq!(stack.len(), 42);
    assert_eq!(stack.size(), (1280, 1024));

    // Decode bits 2..10 by comparing each pattern with its inverse where the true
    // projector coordinate is at least 1.5 px from a stripe edge.
    let frames: Vec<Image<f32>> = (0..42).map(|i| stack.frame_f32(i).unwrap()).collect();
    let (mut right, mut total) = (0usize, 0usize);
    for i in 0..n {
        if !gt.lit.as_slice()[i] {
            continue;
        }
        for (axis, coord) in [gt.proj_x.as_slice()[i], gt.proj_y.as_slice()[i]].into_iter().enumerate() {
            for k in 2..10u32 {
                let period = f64::from(1u32 << k);
                let r = (f64::from(coord) + 0.5).rem_euclid(period);
                if r.min(period - r) < 1.5 {
                    continue;
                }
                let bit = ((coord.round() as i64) >> k) & 1 == 1;
                let f = 2 + axis * 20 + 2 * k as usize;
                let seen = frames[f].as_slice()[i] > frames[f + 1].as_slice()[i];
                right += usize::from(seen == bit);
                total += 1;
            }
        }
    }
    let rate = right as f64 / total as f64;
    assert!(total > n, "checked {total} bits");
    assert!(rate > 0.999, "bits right: {rate}");

    // Shadowed pixels stay near the black level under white light.
    let (white, black) = (&frames[0], &frames[1]);
    let o = rig.options();
    let (mut d, mut m) = (0.0, 0usize);
    for i in 0..n {
        if gt.visibility.as_slice()[i] == Visibility::Shadowed {
            d += f64::from(white.as_slice()[i] - black.as_slice()[i]);
            m += 1;
        }
    }
    let global = o.exposure_dn * 0.8 * o.global_fraction;
    assert!(d / (m as f64) < global + 1.0, "shadows: white - black = {}", d / m as f64);
}
