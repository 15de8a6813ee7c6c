//! Behaviour of the virtual rig on the (quarter-resolution) demo scene.

use lumetric::frames::Frame;
use lumetric::hw::{HwError, ProCam};
use lumetric::Image;
use lumetric_sim::scenes::{small_demo_rig, small_demo_rig_with};
use lumetric_sim::{SimOptions, VirtualRig, Visibility};
use nalgebra::Vector3;

fn flat(rig: &VirtualRig, level: u8) -> Image<u8> {
    let (w, h) = rig.projector_size();
    Image::new(w as usize, h as usize, level)
}

fn u8_frame(f: Frame) -> Image<u8> {
    match f {
        Frame::U8(i) => i,
        Frame::U16(_) => panic!("expected an 8-bit frame"),
    }
}

#[test]
fn ground_truth_reprojects_into_both_devices() {
    let rig = small_demo_rig().unwrap();
    let gt = rig.ground_truth();
    let (w, h) = gt.lit.size();
    let mut checked = 0;
    for y in 0..h {
        for x in 0..w {
            let p = gt.points[(x, y)];
            if p[0].is_nan() {
                assert_eq!(gt.visibility[(x, y)], Visibility::NoHit);
                continue;
            }
            let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            assert!((p.z - f64::from(gt.depth[(x, y)])).abs() < 1e-9);
            let c = rig.camera().project(&p).unwrap();
            assert!((c.x - x as f64).abs() < 1e-3 && (c.y - y as f64).abs() < 1e-3, "camera {c:?} vs {x},{y}");
            if gt.lit[(x, y)] {
                let q = rig.projector().project(&rig.projector_from_camera().transform_point(&p)).unwrap();
                let (px, py) = (f64::from(gt.proj_x[(x, y)]), f64::from(gt.proj_y[(x, y)]));
                assert!((q.x - px).abs() < 1e-3 && (q.y - py).abs() < 1e-3, "projector {q:?} vs {px},{py}");
                assert!(rig.projector().contains(px, py));
                checked += 1;
            } else {
                assert!(gt.proj_x[(x, y)].is_nan() && gt.proj_y[(x, y)].is_nan());
                assert_eq!(gt.shading[(x, y)], 0.0);
            }
        }
    }
    assert!(checked > w * h / 2);
}

#[test]
fn depths_match_the_analytic_surfaces() {
    let rig = small_demo_rig().unwrap();
    let gt = rig.ground_truth();
    let centre = Vector3::new(90.0, -60.0, 850.0);
    let mut seen = [0usize; 4];
    for i in 0..gt.lit.len() {
        let p = gt.points.as_slice()[i];
        let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        match gt.surface.as_slice()[i] {
            0 => assert!((p.z - 900.0).abs() < 1e-3, "back plane at {p:?}"),
            2 => assert!(
                (p.z - 875.0).abs() < 1e-3 || (p.y - 110.0).abs() < 1e-3,
                "the step is seen on its top or its riser: {p:?}"
            ),
            3 => assert!(((p - centre).norm() - 60.0).abs() < 1e-3, "sphere at {p:?}"),
            _ => {}
        }
        if let Some(s) = seen.get_mut(usize::from(gt.surface.as_slice()[i])) {
            *s += 1;
        }
    }
    assert!(seen.iter().all(|&n| n > 100), "{seen:?}");
}

#[test]
fn cast_shadows_are_dark_under_white_light() {
    let mut rig = small_demo_rig().unwrap();
    let gt = rig.ground_truth().clone();
    assert!(gt.count(Visibility::Shadowed) > 100);
    let white = u8_frame(rig.capture(&flat(&rig, 255)).unwrap());
    let black = u8_frame(rig.capture(&flat(&rig, 0)).unwrap());
    let o = rig.options().clone();
    let (mut shadow_diff, mut n_shadow, mut lit_diff, mut n_lit) = (0.0, 0usize, 0.0, 0usize);
    for i in 0..white.len() {
        let d = f64::from(white.as_slice()[i]) - f64::from(black.as_slice()[i]);
        match gt.visibility.as_slice()[i] {
            Visibility::Shadowed => {
                // Only the global term differs between the two frames in a shadow.
                let global =
                    o.exposure_dn * f64::from(gt.albedo.as_slice()[i]) * o.global_fraction * (1.0 - o.black_level);
                assert!(d < global + 9.0, "shadow pixel {i}: white - black = {d}, global {global}");
                shadow_diff += d;
                n_shadow += 1;
            }
            Visibility::Lit => {
                lit_diff += d;
                n_lit += 1;
            }
            _ => {}
        }
    }
    let (shadow_mean, lit_mean) = (shadow_diff / n_shadow as f64, lit_diff / n_lit as f64);
    assert!(shadow_mean < 0.8 * 0.02 * 200.0 + 1.0, "shadow white - black mean {shadow_mean}");
    assert!(lit_mean > 100.0, "lit white - black mean {lit_mean}");
}

#[test]
fn white_minus_black_is_proportional_to_shading() {
    let rig = small_demo_rig().unwrap();
    let o = rig.options().clone();
    let gt = rig.ground_truth();
    let white = rig.expected(&flat(&rig, 255)).unwrap();
    let black = rig.expected(&flat(&rig, 0)).unwrap();
    let mut n = 0;
    for i in 0..white.len() {
        if gt.visibility.as_slice()[i] == Visibility::NoHit {
            continue;
        }
        let d = f64::from(white.as_slice()[i] - black.as_slice()[i]);
        let s = f64::from(gt.shading.as_slice()[i]);
        let a = f64::from(gt.albedo.as_slice()[i]);
        let want = o.exposure_dn * (1.0 - o.black_level) * (s + o.global_fraction * a);
        assert!((d - want).abs() < 1e-3 * want.max(1.0), "pixel {i}: {d} vs {want}");
        n += 1;
    }
    assert!(n > white.len() / 2);

    // The same through noisy, quantised captures without global light: a line through 0.
    let mut rig = small_demo_rig_with(SimOptions { global_fraction: 0.0, ..SimOptions::default() }).unwrap();
    let white = u8_frame(rig.capture(&flat(&rig, 255)).unwrap());
    let black = u8_frame(rig.capture(&flat(&rig, 0)).unwrap());
    let gt = rig.ground_truth();
    let (mut sxy, mut sxx, mut pairs) = (0.0, 0.0, Vec::new());
    for i in 0..white.len() {
        if gt.lit.as_slice()[i] {
            let s = f64::from(gt.shading.as_slice()[i]);
            let d = f64::from(white.as_slice()[i]) - f64::from(black.as_slice()[i]);
            sxy += s * d;
            sxx += s * s;
            pairs.push((s, d));
        }
    }
    let slope = sxy / sxx;
    let want = o.exposure_dn * (1.0 - o.black_level);
    assert!((slope - want).abs() < 0.01 * want, "slope {slope}, expected {want}");
    let rms = (pairs.iter().map(|(s, d)| (d - slope * s).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt();
    assert!(rms < 3.5, "residual rms {rms} DN is more than the noise");
}

#[test]
fn noise_matches_read_plus_shot_plus_quantisation() {
    // Ambient light lifts the shadows well clear of 0, where clipping would bias the variance.
    let o = SimOptions { read_noise_dn: 1.5, gain_e_per_dn: 10.0, ambient: 0.05, ..SimOptions::default() };
    let mut rig = small_demo_rig_with(o.clone()).unwrap();
    let pattern = flat(&rig, 160);
    let mean = rig.expected(&pattern).unwrap();
    let n_frames = 40;
    let n = mean.len();
    let (mut sum, mut sum2) = (vec![0.0f64; n], vec![0.0f64; n]);
    for _ in 0..n_frames {
        let f = u8_frame(rig.capture(&pattern).unwrap());
        for (i, &v) in f.as_slice().iter().enumerate() {
            sum[i] += f64::from(v);
            sum2[i] += f64::from(v) * f64::from(v);
        }
    }
    // Pool the variance over lit pixels, and separately over dark (shadowed) ones.
    for (name, group) in [("lit", Visibility::Lit), ("shadowed", Visibility::Shadowed)] {
        let (mut measured, mut predicted, mut count, mut bias) = (0.0, 0.0, 0usize, 0.0);
        for i in 0..n {
            let s = f64::from(mean.as_slice()[i]);
            if rig.ground_truth().visibility.as_slice()[i] != group || !(4.0..=250.0).contains(&s) {
                continue;
            }
            let m = sum[i] / f64::from(n_frames);
            measured += (sum2[i] - f64::from(n_frames) * m * m) / f64::from(n_frames - 1);
            predicted += o.read_noise_dn.powi(2) + s / o.gain_e_per_dn + 1.0 / 12.0;
            bias += m - s;
            count += 1;
        }
        assert!(count > 100, "{name}: {count} pixels");
        let ratio = (measured / predicted).sqrt();
        assert!((ratio - 1.0).abs() < 0.1, "{name}: measured/predicted sigma = {ratio}");
        assert!((bias / count as f64).abs() < 0.1, "{name}: mean bias {}", bias / count as f64);
    }
}

#[test]
fn captures_are_deterministic_for_a_seed() {
    let mut a = small_demo_rig().unwrap();
    let mut b = small_demo_rig().unwrap();
    let p = Image::from_fn(256, 192, |x, y| ((x * 7 + y * 3) % 256) as u8);
    let a0 = a.capture(&p).unwrap();
    let a1 = a.capture(&p).unwrap();
    assert_eq!(a0, b.capture(&p).unwrap());
    assert_eq!(a1, b.capture(&p).unwrap());
    assert_ne!(a0, a1, "each capture draws fresh noise");
    assert_eq!(a.frame_index(), 2);
    a.set_frame_index(0);
    assert_eq!(a.capture(&p).unwrap(), a0, "replaying the stream");
    let mut c = small_demo_rig_with(SimOptions { seed: 99, ..SimOptions::default() }).unwrap();
    assert_ne!(c.capture(&p).unwrap(), a0);
}

#[test]
fn a_pattern_of_the_wrong_size_is_an_error() {
    let mut rig = small_demo_rig().unwrap();
    let e = rig.capture(&Image::new(100, 192, 0u8)).unwrap_err();
    assert!(matches!(e, HwError::PatternSize { got_w: 100, got_h: 192, want_w: 256, want_h: 192 }), "{e:?}");
    assert_eq!(rig.frame_index(), 0);
    assert!(rig.expected(&Image::new(256, 191, 0u8)).is_err());
}

#[test]
fn twelve_bit_output_scales_and_clips() {
    let o = SimOptions { bit_depth: 12, exposure_dn: 200.0 * 16.0, ..SimOptions::noiseless() };
    let mut rig = small_demo_rig_with(o).unwrap();
    let mut rig8 = small_demo_rig_with(SimOptions::noiseless()).unwrap();
    let white = rig.capture(&flat(&rig, 255)).unwrap();
    let white8 = u8_frame(rig8.capture(&flat(&rig8, 255)).unwrap());
    let Frame::U16(white) = white else { panic!("expected 16-bit frame") };
    for (&a, &b) in white.as_slice().iter().zip(white8.as_slice()) {
        assert!((f64::from(a) / 16.0 - f64::from(b)).abs() <= 0.6, "{a} vs {b}");
    }
    // Overexposed: clipped at 4095.
    rig.set_options(SimOptions { bit_depth: 12, exposure_dn: 1e5, ..SimOptions::noiseless() }).unwrap();
    let Frame::U16(hot) = rig.capture(&flat(&rig, 255)).unwrap() else { panic!("expected 16-bit frame") };
    assert_eq!(hot.as_slice().iter().copied().max(), Some(4095));
}

#[test]
fn a_specular_lobe_brightens_the_mirror_direction() {
    use lumetric::geom::camera::CameraModel;
    use lumetric_sim::scenes::look_at;
    use lumetric_sim::{Material, Plane, Scene, Shape};
    // A plane facing the camera; the projector beside the camera: the mirror
    // reflection of the projector centre lies between them, towards the projector.
    let plane = Shape::Plane(Plane { point: Vector3::new(0.0, 0.0, 500.0), normal: Vector3::z() });
    let mut shiny = Material::diffuse(0.5);
    shiny.specular = 0.3;
    shiny.shininess = 200.0;
    let build = |m: Material| {
        VirtualRig::new(
            Scene::new().with(plane.clone(), m).unwrap(),
            CameraModel::pinhole(101, 81, 200.0),
            CameraModel::pinhole(120, 90, 150.0),
            look_at(Vector3::new(100.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 500.0)).inverse(),
            SimOptions::noiseless(),
        )
        .unwrap()
    };
    let matte = build(Material::diffuse(0.5));
    let shiny = build(shiny);
    let (sm, ss) = (&matte.ground_truth().shading, &shiny.ground_truth().shading);
    // The mirror point of the projector centre (100, 0, 0) in the plane z = 500 seen
    // from the camera is at x = 50: pixel 50 + 200·50/500 = 70.
    let at = |img: &Image<f32>, x: usize| img[(x, 40)];
    assert!(at(ss, 70) > at(sm, 70) * 0.7 + 0.25, "highlight {} vs matte {}", at(ss, 70), at(sm, 70));
    assert!((at(ss, 5) - 0.7 * at(sm, 5)).abs() < 0.01, "far from the highlight only the diffuse part");
}
