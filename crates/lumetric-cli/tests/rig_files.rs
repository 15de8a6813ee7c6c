//! Issue 10 item 5 at the command line: the rig's length unit carried into reconstruct's
//! outputs, labels and flags; rigs in OpenCV files with other key names (--keys) and in
//! two files (--rig A --rig B).

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};
use std::process::Output;

use lumetric::geom::rig::{OpenCvKeys, Rig, RigMetadata, SizeKey};
use lumetric::geom::units::LengthUnit;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A small simulated capture, decoded: (temp dir, decoded folder, the simulated rig.toml).
fn decoded() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("cap");
    let o = lumetric(&["simulate", "--scene", "small", "--out", s(&cap)]);
    assert!(o.status.success(), "simulate failed: {}", stderr(&o));
    let dec = tmp.path().join("dec");
    let o = lumetric(&["decode", s(&cap), "--out", s(&dec)]);
    assert!(o.status.success(), "decode failed: {}", stderr(&o));
    (tmp, dec, cap.join("rig.toml"))
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("reconstruct.json")).unwrap()).unwrap()
}

fn ply_comment(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(400)]).into_owned();
    head.lines().find(|l| l.starts_with("comment lumetric")).unwrap_or_default().to_string()
}

#[test]
fn reconstruct_labels_everything_with_the_rigs_unit() {
    let (tmp, dec, rig_mm) = decoded();
    let mm_out = tmp.path().join("mm");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_mm), "--out", s(&mm_out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mm = report(&mm_out);
    assert_eq!(mm["units"], "mm");
    assert!(ply_comment(&mm_out.join("cloud.ply")).starts_with("comment lumetric: millimetres,"));
    // The same rig in cm: lengths are a tenth, labels say cm, the mm figures agree.
    let (rig, _) = Rig::parse_toml(&std::fs::read_to_string(&rig_mm).unwrap(), "rig.toml").unwrap();
    let mut cm = rig;
    cm.projector_from_camera.translation /= 10.0;
    let rig_cm = tmp.path().join("rig_cm.toml");
    let meta = RigMetadata { units: LengthUnit::Cm, ..RigMetadata::default() };
    std::fs::write(&rig_cm, cm.to_toml_string_with(&meta)).unwrap();
    let cm_out = tmp.path().join("cm");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_cm), "--out", s(&cm_out), "--max-ray-gap", "0.1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(" cm; cloud.ply"), "{}", String::from_utf8_lossy(&o.stdout));
    let r = report(&cm_out);
    assert_eq!(r["units"], "cm");
    let (z_mm, z_cm) = (mm["z_min"].as_f64().unwrap(), r["z_min"].as_f64().unwrap());
    assert!((z_cm * 10.0 - z_mm).abs() < 1e-3 * z_mm, "{z_cm} cm vs {z_mm} mm");
    assert!((r["z_min_mm"].as_f64().unwrap() - z_mm).abs() < 1e-3 * z_mm);
    assert!((r["baseline"].as_f64().unwrap() * 10.0 - mm["baseline"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(
        ply_comment(&cm_out.join("mesh.ply")),
        "comment lumetric: cm, camera frame (x right, y down, z forward)"
    );
    // A rig in board squares of unknown size: no mm figures at all.
    let rig_sq = tmp.path().join("rig_sq.toml");
    let meta = RigMetadata { units: LengthUnit::Square { mm: None }, ..RigMetadata::default() };
    std::fs::write(&rig_sq, rig.to_toml_string_with(&meta)).unwrap();
    let sq_out = tmp.path().join("sq");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_sq), "--out", s(&sq_out), "--obj"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&sq_out);
    assert_eq!(r["units"], "square");
    assert!(r.get("z_min_mm").is_none() && r.get("baseline_mm").is_none(), "{r}");
    assert!(ply_comment(&sq_out.join("cloud.ply")).contains("squares (board units, size in mm unknown)"));
    let obj = std::fs::read_to_string(sq_out.join("mesh.obj")).unwrap();
    assert!(obj.starts_with("# lumetric mesh: squares (board units"), "{}", &obj[..80]);
    // A declared unit that contradicts the file's is refused, naming both.
    let bad_out = tmp.path().join("bad");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_cm), "--out", s(&bad_out), "--rig-units", "mm"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("units is cm but mm was declared"), "{}", stderr(&o));
    assert!(!bad_out.exists());
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_cm), "--out", s(&bad_out), "--rig-units", "parsec"]);
    assert!(stderr(&o).contains("--rig-units: \"parsec\" is not a length unit"), "{}", stderr(&o));
    // The new flag names are in the message under their own spelling.
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_cm), "--out", s(&bad_out), "--max-ray-gap", "-1"]);
    assert!(stderr(&o).contains("--max-ray-gap: must be a positive number, got -1"), "{}", stderr(&o));
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_cm), "--out", s(&bad_out), "--z-range", "1,2"]);
    assert!(stderr(&o).contains("and --z-range (in cm)"), "{}", stderr(&o));
}

#[test]
fn reconstruct_reads_other_key_names_and_two_files() {
    let (tmp, dec, rig_toml) = decoded();
    let (rig, _) = Rig::parse_toml(&std::fs::read_to_string(&rig_toml).unwrap(), "rig.toml").unwrap();
    let want = tmp.path().join("want");
    assert!(lumetric(&["reconstruct", s(&dec), "--rig", s(&rig_toml), "--out", s(&want)]).status.success());
    let want = report(&want);
    // Other key names, in JSON, through keys.toml.
    let keys = OpenCvKeys {
        name: "custom".into(),
        camera_k: "CamMat".into(),
        camera_dist: "CamDist".into(),
        camera_size: SizeKey::Absent,
        projector_k: "ProMat".into(),
        projector_dist: "ProDist".into(),
        projector_size: SizeKey::Absent,
        rotation: "Rot".into(),
        translation: "Trans".into(),
        units: None,
    };
    let file = tmp.path().join("calib.json");
    std::fs::write(&file, rig.to_file_storage(&keys).unwrap().to_json_string()).unwrap();
    let out = tmp.path().join("k");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&file), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no known calibration keys (found CamMat, CamDist, ProMat"), "{}", stderr(&o));
    let map = tmp.path().join("keys.toml");
    std::fs::write(
        &map,
        "camera_matrix = \"CamMat\"\ncamera_distortion = \"CamDist\"\nprojector_matrix = \"ProMat\"\n\
         projector_distortion = \"ProDist\"\nrotation = \"Rot\"\ntranslation = \"Trans\"\nunits = \"mm\"\n",
    )
    .unwrap();
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&file), "--keys", s(&map), "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(report(&out)["points"], want["points"]);
    // OpenCV's stereo_calib layout: intrinsics.yml + extrinsics.yml, sizes from the capture.
    let fs = rig.to_file_storage(&OpenCvKeys::opencv_stereo()).unwrap();
    let (mut intr, mut extr) =
        (lumetric::geom::opencv::FileStorage::new("i"), lumetric::geom::opencv::FileStorage::new("e"));
    for (k, v) in fs.entries() {
        if k == "R" || k == "T" {
            extr.insert(k.clone(), v.clone())
        } else {
            intr.insert(k.clone(), v.clone())
        }
    }
    let (ip, ep) = (tmp.path().join("intrinsics.yml"), tmp.path().join("extrinsics.yml"));
    std::fs::write(&ip, intr.to_yaml_string()).unwrap();
    std::fs::write(&ep, extr.to_yaml_string()).unwrap();
    let out2 = tmp.path().join("two");
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&ip), "--out", s(&out2)]);
    assert!(stderr(&o).contains("--rig intrinsics.yml --rig extrinsics.yml"), "{}", stderr(&o));
    let o = lumetric(&["reconstruct", s(&dec), "--rig", s(&ip), "--rig", s(&ep), "--out", s(&out2)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(report(&out2)["points"], want["points"]);
    assert!(report(&out2)["rig"].as_str().unwrap().contains(" + "));
}
