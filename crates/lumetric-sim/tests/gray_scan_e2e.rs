//! End to end on the virtual rig: Gray-code scan of the demo scene at full size
//! (1280×1024 camera, 1024×768 projector, default noise), decoded, triangulated
//! and scored against ground truth — the acceptance figures of the foundation.

use lumetric::codec::gray::GrayCode;
use lumetric::geom::triangulate::{self, Method, TriangulateOptions};
use lumetric_sim::eval::{run_gray_scan, true_rig};
use lumetric_sim::scenes::demo_rig;
use proptest::prelude::*;

#[test]
fn demo_scan_meets_the_accuracy_bar() {
    let mut rig = demo_rig().expect("demo rig");
    let codec = GrayCode::new(1024, 768).expect("codec");
    let tri = TriangulateOptions { method: Method::Column, ..TriangulateOptions::default() };
    let scan = run_gray_scan(&mut rig, &codec, &tri, 0.0).expect("scan");
    let r = &scan.report;
    eprintln!("{r:#?}");
    assert!(r.exact_column_fraction >= 0.995, "exact columns {}", r.exact_column_fraction);
    assert!(r.exact_row_fraction.expect("rows coded") >= 0.995, "exact rows {:?}", r.exact_row_fraction);
    assert!(r.false_valid_fraction <= 0.001, "false valid {}", r.false_valid_fraction);
    assert!(r.error_to_quantization_ratio <= 1.2, "rms {} vs quantisation {}", r.rms_error_mm, r.quantization_rms_mm);
    // Quantisation on this rig: about z²/(f·b)/√12 ≈ 0.9 mm at 850 mm; a wildly
    // different figure means the geometry or the reference is wrong.
    assert!((0.5..1.5).contains(&r.quantization_rms_mm), "quantisation rms {}", r.quantization_rms_mm);
    assert!(r.completeness > 0.85, "completeness {}", r.completeness);
    assert_eq!(r.gross_column_error_fraction, 0.0);
    assert_eq!(scan.cloud.len(), r.valid_pixels);
    assert!(!scan.mesh.faces.is_empty());

    // The midpoint method with rows and columns is scored the same way.
    let mid = TriangulateOptions { method: Method::Midpoint, max_ray_gap_mm: 5.0, ..TriangulateOptions::default() };
    let points = triangulate::triangulate(&scan.correspondence, &true_rig(&rig), &mid).expect("midpoint");
    let rm = lumetric_sim::eval::evaluate(&scan.correspondence, &points, rig.ground_truth(), &true_rig(&rig), &mid)
        .expect("evaluate");
    eprintln!("midpoint: rms {} mm, quantisation {} mm", rm.rms_error_mm, rm.quantization_rms_mm);
    assert!(rm.error_to_quantization_ratio <= 1.2, "midpoint rms {} vs {}", rm.rms_error_mm, rm.quantization_rms_mm);
}

#[test]
fn shadows_are_not_reported_valid_without_noise_either() {
    let mut rig = lumetric_sim::scenes::small_demo_rig_with(lumetric_sim::SimOptions::noiseless()).expect("rig");
    let codec = GrayCode::new(256, 192).expect("codec");
    let scan = run_gray_scan(&mut rig, &codec, &TriangulateOptions::default(), 0.0).expect("scan");
    assert_eq!(scan.report.false_valid_fraction, 0.0);
    assert!(scan.report.exact_column_fraction > 0.999, "{}", scan.report.exact_column_fraction);
}

/// The demo rig's calibration, ray cast once for all cases.
fn demo_calibration() -> &'static lumetric::geom::rig::Rig {
    static RIG: std::sync::OnceLock<lumetric::geom::rig::Rig> = std::sync::OnceLock::new();
    RIG.get_or_init(|| true_rig(&demo_rig().expect("rig")))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// A point seen by both devices of the demo rig triangulates back to itself.
    #[test]
    fn triangulating_a_projected_point_returns_it(x in -250f64..250.0, y in -200f64..200.0, z in 700f64..950.0) {
        let rig = demo_calibration();
        let p = nalgebra::Vector3::new(x, y, z);
        let cam = rig.camera.project(&p).expect("in front of the camera");
        let pp = rig.projector.project(&rig.projector_from_camera.transform_point(&p)).expect("in front of the projector");
        let back = triangulate::triangulate_column(rig, cam.x, cam.y, pp.x).expect("column");
        prop_assert!((back - p).norm() < 1e-6 * z, "column: {back:?} vs {p:?}");
        let (mid, gap) = triangulate::triangulate_midpoint(rig, cam.x, cam.y, pp.x, pp.y).expect("midpoint");
        prop_assert!((mid - p).norm() < 1e-6 * z && gap < 1e-6 * z);
    }
}
