//! `--exposures` end to end: simulate a bracketed capture of the HDR scene,
//! decode it (fused), compare with one exposure; bad exposure lists and bad
//! `[hdr]` manifests fail on one line and write nothing.

mod support;
use support::{assert_clean_failure, exact_coverage, lumetric, ok, s};

#[test]
fn simulate_and_decode_a_bracketed_hdr_capture() {
    let tmp = tempfile::tempdir().expect("temp");
    let (single, multi) = (tmp.path().join("single"), tmp.path().join("multi"));
    let common = ["simulate", "--scene", "hdr", "--hdr-ratio", "400"];
    ok(&lumetric(&[&common[..], &["--out", s(&single)]].concat()));
    let out = lumetric(&[&common[..], &["--exposures", "1,10,100", "--out", s(&multi)]].concat());
    ok(&out);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains("wrote 102 frames") && said.contains("34 per exposure at exposures 1, 10, 100"), "{said}");
    let text = std::fs::read_to_string(multi.join("capture.toml")).expect("manifest");
    assert!(text.contains("[hdr]\nexposures = [1.0, 10.0, 100.0]"), "{text}");
    assert!(multi.join("frame_00_e2.png").is_file() && multi.join("frame_33_e0.png").is_file());
    assert!(!multi.join("frame_00.png").exists());

    let (ds, dm) = (tmp.path().join("ds"), tmp.path().join("dm"));
    ok(&lumetric(&["decode", s(&single), "--out", s(&ds)]));
    let out = lumetric(&["decode", s(&multi), "--out", s(&dm), "--json"]);
    ok(&out);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(j["frames"], 102);
    assert_eq!(j["hdr"]["frames_in"], 102);
    assert_eq!(j["hdr"]["frames_per_exposure"], 34);
    assert_eq!(j["hdr"]["exposures"], serde_json::json!([1.0, 10.0, 100.0]));
    assert_eq!(j["hdr"]["fused_units_per_dn"], 1.0);
    let on_disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dm.join("decode.json")).expect("decode.json")).expect("json");
    assert_eq!(on_disk["hdr"], j["hdr"]);
    let (cs, cm) = (exact_coverage(&single, &ds), exact_coverage(&multi, &dm));
    println!("coverage: single {cs:.3}, multi {cm:.3}");
    assert!(cm > 0.8 && cm > cs + 0.3, "single {cs}, multi {cm}");
}

#[test]
fn bad_exposures_fail_before_anything_is_written() {
    let tmp = tempfile::tempdir().expect("temp");
    let out_dir = tmp.path().join("o");
    let o = s(&out_dir);
    for (args, want) in [
        (
            vec!["simulate", "--scene", "hdr", "--exposures", "1,-4"],
            "--exposures: an exposure must be a positive number, got -4",
        ),
        (vec!["simulate", "--exposures", "1,nan"], "--exposures: an exposure must be a positive number, got NaN"),
        (vec!["simulate", "--exposures", "0"], "--exposures: an exposure must be a positive number, got 0"),
        (vec!["simulate", "--exposures", "2,2"], "--exposures: exposure 2 is given twice"),
        (
            vec!["simulate", "--scene", "hdr", "--hdr-ratio", "inf"],
            "--hdr-ratio: must be a number from 10 to 1e6, got inf",
        ),
        (vec!["simulate", "--hdr-ratio", "1000"], "--hdr-ratio applies to --scene hdr and hdr-smiss only"),
        (vec!["patterns", "--exposures", "1,inf"], "--exposures: an exposure must be a positive number, got inf"),
        (
            vec!["patterns", "--exposures", "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17"],
            "--exposures: 17 exposures, expected at most 16",
        ),
    ] {
        let res = lumetric(&[&args[..], &["--out", o]].concat());
        assert_clean_failure(&res, &[want], &out_dir);
    }
}

#[test]
fn bad_hdr_manifests_name_the_entry() {
    let tmp = tempfile::tempdir().expect("temp");
    let cap = tmp.path().join("cap");
    ok(&lumetric(&["patterns", "--projector", "4x2", "--axes", "x", "--exposures", "1,8", "--out", s(&cap)]));
    let text = std::fs::read_to_string(cap.join("capture.toml")).expect("manifest");
    for i in 0..6 {
        for k in 0..2 {
            let img = lumetric::Image::new(4, 2, 100u8);
            lumetric::io::write_png_u8(&cap.join(format!("frame_{i:02}_e{k}.png")), &img).expect("png");
        }
    }
    let out_dir = tmp.path().join("dec");
    for (edit, want) in [
        (
            text.replace("exposures = [1.0, 8.0]", "exposures = [1.0, -8.0]"),
            "hdr.exposures: an exposure must be a positive number, got -8",
        ),
        (text.replacen("exposure = 8.0", "exposure = 3.0", 1), "frame[6].exposure: 3 is not in hdr.exposures [1, 8]"),
        (text.replacen("exposure = 1.0\n", "", 1), "frame[0].exposure: missing, expected one of hdr.exposures [1, 8]"),
        (
            text.replace("exposures = [1.0, 8.0]", "exposures = [1.0, 8.0]\nnoise_floor = -1.0"),
            "hdr.noise_floor: -1, expected grey levels",
        ),
        (
            text.replace("exposures = [1.0, 8.0]", "exposures = [1.0, 8.0]\nsaturation = nan"),
            "hdr.saturation: must be a positive number (grey levels), got NaN",
        ),
        (
            text.replace("[hdr]\nexposures = [1.0, 8.0]\n", ""),
            "frame[0].exposure: given without an [hdr] exposures list",
        ),
    ] {
        std::fs::write(cap.join("capture.toml"), &edit).expect("write");
        let res = lumetric(&["decode", s(&cap), "--out", s(&out_dir)]);
        assert_clean_failure(&res, &["capture.toml", want], &out_dir);
    }
    // The frames of one exposure in another order than the first's.
    let block = |f: &str, bit: u32| {
        format!("file = \"{f}\"\npattern = \"pattern_{}.png\"\nkind = \"gray\"\naxis = \"x\"\nbit = {bit}", &f[6..8])
    };
    let swapped = text
        .replace(&block("frame_02_e1.png", 1), &block("frame_02_e1.png", 0))
        .replace(&block("frame_04_e1.png", 0), &block("frame_04_e1.png", 1));
    assert_ne!(swapped, text);
    std::fs::write(cap.join("capture.toml"), &swapped).expect("write");
    let res = lumetric(&["decode", s(&cap), "--out", s(&out_dir)]);
    assert_clean_failure(
        &res,
        &["capture.toml", "frame[8]: the gray x bit 0 frame at exposure 8 stands where"],
        &out_dir,
    );
}
