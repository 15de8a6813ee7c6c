//! End-to-end tests of the virtual rail (issue 5 item 6) with the reference
//! shift-and-sum reconstruction of `lumetric::integral`.

use std::time::Instant;

use lumetric::integral::{reconstruct, reconstruct_region, ReconstructOptions};
use lumetric::Image;
use lumetric_sim::rail::{
    crop, occlusion_scene, pearson, rail_positions, ranging_scene, registered, render_rail, seed_camera, Layer,
    LayerKind, RailCamera, RailOptions, RailScene, Texture,
};

fn centroid(img: &Image<f32>) -> [f64; 2] {
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in 0..img.height() {
        for (x, &v) in img.row(y).iter().enumerate() {
            s += f64::from(v);
            sx += f64::from(v) * x as f64;
            sy += f64::from(v) * y as f64;
        }
    }
    [sx / s, sy / s]
}

/// A small bright square on a black sky moves between views by
/// `−(X_k − X_ref)·f/(c·z)` px: exactly `ElementalSet::sample_offset_px`.
#[test]
fn a_point_target_moves_by_the_sample_offset() {
    let cam = RailCamera { width: 72, height: 48, ..seed_camera() };
    let z = 500.0;
    let footprint = z / cam.focal_px(); // 4.2 cm
    let scene = RailScene {
        layers: vec![Layer {
            range_m: z,
            kind: LayerKind::Target {
                name: "dot".into(),
                centre_m: [0.3 * footprint, -0.2 * footprint],
                size_m: [3.0 * footprint, 2.5 * footprint],
                texture: Texture::Constant(1.0),
            },
        }],
        sky: 0.0,
    };
    let positions = [[-1.1, 0.0], [-0.37, 0.0], [0.0, 0.0], [0.61, 0.4], [1.23, -0.25]];
    let (set, truth) = render_rail(&scene, &cam, &positions, &RailOptions::noiseless(16)).unwrap();
    assert_eq!(set.reference(), 2);
    let c_ref = centroid(&set.images()[2]);
    let [cx, cy] = cam.principal_point();
    // 16×16 samples per pixel put each edge within 1/32 px: so is the centroid.
    assert!((c_ref[0] - cx - 0.3).abs() < 0.032 && (c_ref[1] - cy + 0.2).abs() < 0.032, "{c_ref:?}");
    for (k, p) in positions.iter().enumerate() {
        let c = centroid(&set.images()[k]);
        let moved = [c[0] - c_ref[0], c[1] - c_ref[1]];
        let want = [-p[0] * cam.focal_px() / z, -p[1] * cam.focal_px() / z];
        let offset = set.sample_offset_px(k, z);
        for a in 0..2 {
            assert!((moved[a] - want[a]).abs() < 0.063, "view {k}: moved {moved:?}, expected {want:?}");
            assert!((offset[a] - want[a]).abs() < 1e-9, "view {k}: offset {offset:?}, expected {want:?}");
        }
    }
    assert_eq!(truth.targets[0].range_m, z);
    assert_eq!(*truth.range_m.get(36, 24).unwrap(), 500.0);
    assert!(truth.range_m.get(0, 0).unwrap().is_infinite());
}

/// The seed's experiment 1: a vehicle at 228 m behind a tree line at 220 m,
/// 17 views over a 7 m pickup. Measure: Pearson correlation, over the
/// vehicle's bbox in the reference image, with the reference view rendered
/// without foliage; for a single elemental image, the image sampled at its
/// offset for 228 m (registered to the reference grid), the best of the 17.
#[test]
fn the_reconstruction_sees_the_vehicle_through_the_trees() {
    let cam = RailCamera { height: 160, ..seed_camera() };
    let t0 = Instant::now();
    let (set, truth) =
        render_rail(&occlusion_scene(), &cam, &rail_positions(17, 7.0), &RailOptions::default()).unwrap();
    let render_s = t0.elapsed().as_secs_f64();
    let vehicle = truth.targets.iter().find(|t| t.name == "vehicle").unwrap();
    let bbox = vehicle.bbox;
    assert!(bbox.width >= 150 && bbox.height >= 55, "{bbox:?}");
    let clear = crop(&truth.unoccluded, bbox);
    let r = reconstruct(&set, vehicle.range_m, &ReconstructOptions::default()).unwrap();
    let rec = crop(&r.image, bbox);
    assert!(rec.iter().all(|v| !v.is_nan()), "every view overlaps the vehicle");
    let c_rec = pearson(&rec, &clear);
    let singles: Vec<f64> =
        (0..set.len()).map(|k| pearson(&registered(&set, k, vehicle.range_m, bbox), &clear)).collect();
    let best = singles.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // At the foliage's range the vehicle is blurred instead.
    let c_trees =
        pearson(&crop(&reconstruct(&set, 220.0, &ReconstructOptions::default()).unwrap().image, bbox), &clear);
    println!(
        "occlusion: {} views {}x{} rendered in {render_s:.2} s; correlation at 228 m {c_rec:.3}, at 220 m {c_trees:.3}, \
         best single view {best:.3} (ratio {:.2}); singles {singles:.2?}",
        set.len(),
        cam.width,
        cam.height,
        c_rec / best
    );
    assert!(c_rec >= 2.0 * best, "reconstruction {c_rec:.3} vs best single view {best:.3}");
    assert!(c_rec > c_trees, "228 m {c_rec:.3} vs 220 m {c_trees:.3}");
}

/// The seed's experiment 2 scene: each target reconstructed at its true
/// range correlates better with a noiseless render of the target alone than
/// at ±3 MLR.
#[test]
fn each_target_is_sharpest_at_its_range() {
    let cam = seed_camera();
    let scene = ranging_scene();
    let opts = RailOptions { supersample: 2, ..RailOptions::default() };
    let t0 = Instant::now();
    let (set, truth) = render_rail(&scene, &cam, &rail_positions(15, 9.0), &opts).unwrap();
    println!(
        "ranging: {} views {}x{} rendered in {:.2} s",
        set.len(),
        cam.width,
        cam.height,
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(truth.targets.len(), 4);
    for t in &truth.targets {
        assert!(t.bbox.width >= 78 && t.bbox.height >= 48, "{}: {:?}", t.name, t.bbox);
        assert_eq!(*truth.range_m.get(t.bbox.x0 + 5, t.bbox.y0 + 5).unwrap() as f64, t.range_m as f32 as f64);
        let layer = scene.layers.iter().find(|l| matches!(&l.kind, LayerKind::Target { name, .. } if *name == t.name));
        let alone = RailScene { layers: vec![layer.unwrap().clone()], sky: scene.sky };
        let (pin, _) = render_rail(&alone, &cam, &[[0.0, 0.0]], &RailOptions::noiseless(2)).unwrap();
        let want = crop(&pin.images()[0], t.bbox);
        let mlr = set.mlr_m(t.range_m);
        let corr = |z: f64| {
            let mut out = Image::new(1, 1, 0.0);
            reconstruct_region(&set, z, t.bbox, &ReconstructOptions::default(), &mut out).unwrap();
            pearson(out.as_slice(), &want)
        };
        let (at, near, far) = (corr(t.range_m), corr(t.range_m - 3.0 * mlr), corr(t.range_m + 3.0 * mlr));
        println!(
            "{} at {} m (MLR {mlr:.2} m): correlation {at:.3}, at -3 MLR {near:.3}, at +3 MLR {far:.3}",
            t.name, t.range_m
        );
        assert!(at > near && at > far, "{}: {at:.3} vs {near:.3} / {far:.3}", t.name);
        assert!(at > 0.9, "{}: {at:.3}", t.name);
    }
}
