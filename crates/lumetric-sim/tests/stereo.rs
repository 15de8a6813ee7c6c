//! Two-camera structured light on the virtual rig: the camera–camera cloud against
//! the error that code quantisation alone causes.

use lumetric::codec::gray::GrayCode;
use lumetric::geom::stereo_match::StereoMatchOptions;
use lumetric_sim::stereo::{demo_stereo_rig, run_stereo_gray_scan};
use lumetric_sim::SimOptions;

#[test]
fn second_camera_truth_is_the_same_scene_seen_from_its_pose() {
    let rig = demo_stereo_rig(0.25, SimOptions::default()).unwrap();
    let (t1, t2) = (rig.camera1.ground_truth(), rig.camera2.ground_truth());
    assert!(t2.lit_count() > 20_000, "camera 2 sees {} lit pixels", t2.lit_count());
    // Every lit camera-2 point, taken to camera 1's frame and projected, lands in the
    // projector where camera 2's truth says it does.
    let c12 = rig.camera2_from_camera1().inverse();
    let pfc = rig.camera1.projector_from_camera();
    let mut worst: f64 = 0.0;
    for (i, p) in t2.points.as_slice().iter().enumerate() {
        if !t2.lit.as_slice()[i] {
            continue;
        }
        let p1 = c12.transform_point(&nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])));
        let q = rig.camera1.projector().project(&pfc.transform_point(&p1)).unwrap();
        worst = worst.max((q.x - f64::from(t2.proj_x.as_slice()[i])).abs());
        worst = worst.max((q.y - f64::from(t2.proj_y.as_slice()[i])).abs());
        // Depth is camera 2's own z.
        assert!((f64::from(t2.depth.as_slice()[i]) - f64::from(p[2])).abs() < 1e-3);
    }
    assert!(worst < 1e-2, "projector coordinates off by {worst} px");
    // The two cameras see the back plane at different depths (camera 2 is turned).
    let mean = |t: &lumetric_sim::GroundTruth| {
        let z: Vec<f64> = t.depth.as_slice().iter().filter(|z| z.is_finite()).map(|&z| f64::from(z)).collect();
        z.iter().sum::<f64>() / z.len() as f64
    };
    assert!((mean(t1) - mean(t2)).abs() > 5.0);
}

fn scan(rows: bool) -> lumetric_sim::stereo::StereoReport {
    let mut rig = demo_stereo_rig(0.25, SimOptions::default()).unwrap();
    let (pw, ph) = (rig.camera1.projector().width, rig.camera1.projector().height);
    let codec = GrayCode::with_axes(pw, ph, true, rows).unwrap();
    let opts = StereoMatchOptions { max_ray_gap: 2.0, ..StereoMatchOptions::default() };
    let t = std::time::Instant::now();
    let scan = run_stereo_gray_scan(&mut rig, &codec, &opts).unwrap();
    println!("{:.2} s", t.elapsed().as_secs_f64());
    println!("stereo, rows coded {rows}: {:?}", scan.report);
    scan.report
}

#[test]
fn camera_camera_cloud_is_within_1_2x_of_code_quantisation() {
    let r = scan(true);
    assert!(r.points as f64 > 0.6 * r.lit_pixels as f64, "{r:?}");
    assert!(r.error_to_quantization_ratio <= 1.2, "{r:?}");
    assert!(r.quantization_rms_mm > 0.0 && r.match_rms_px < 0.25, "{r:?}");
}

#[test]
fn columns_only_match_along_epipolar_lines() {
    let r = scan(false);
    assert!(r.points as f64 > 0.5 * r.lit_pixels as f64, "{r:?}");
    assert!(r.error_to_quantization_ratio <= 1.2, "{r:?}");
}
