//! `lumetric patterns` and `lumetric simulate` for every phase unwrapping rule:
//! the written capture.toml decodes its own patterns, a simulated capture decodes
//! to the true columns, and inconsistent fringe counts are refused in the flag's terms.

mod support;
use support::{lumetric, ok, s};

#[test]
fn patterns_of_every_rule_decode_themselves() {
    for (rule, counts, steps) in [
        ("heterodyne", None, "3"),
        ("heterodyne", Some("63,64"), "4"),
        ("number-theoretic", None, "4"),
        ("number-theoretic", Some("59,64"), "5"),
        ("ladder", Some("1,8,64"), "3"),
    ] {
        let tmp = tempfile::tempdir().expect("temp");
        let pat = tmp.path().join("pat");
        let mut args = vec!["patterns", "--codec", "phase", "--axes", "x", "--unwrap", rule, "--steps", steps];
        if let Some(c) = counts {
            args.extend(["--counts", c]);
        }
        args.extend(["--projector", "1024x16", "--out", s(&pat)]);
        ok(&lumetric(&args));
        let text = std::fs::read_to_string(pat.join("capture.toml")).expect("read");
        let m = lumetric::capture::manifest::Manifest::parse(&text, "capture.toml").expect("valid manifest");
        if rule != "ladder" {
            assert!(text.contains(&format!("unwrap = \"{rule}\"")), "{text}");
        }
        // A camera that sees each pattern at 80 % of its range plus 20 grey levels
        // (an ideal copy would saturate at 255), made from the manifest's own codec.
        use lumetric::codec::Codec;
        let codec = m.phase_codec().expect("codec");
        for (f, kind) in m.frames.iter().zip(m.kinds().expect("kinds")) {
            let frame = codec.pattern(&kind).map(|&v| (f32::from(v) * 0.8 + 20.0) as u8);
            lumetric::io::write_png_u8(&pat.join(&f.file), &frame).expect("write");
        }
        let dec = tmp.path().join("dec");
        ok(&lumetric(&["decode", s(&pat), "--out", s(&dec)]));
        let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
        let mut valid = 0;
        for x in 0..1024 {
            let v = px[(x, 7)];
            if v.is_finite() {
                valid += 1;
                assert!((v - x as f32).abs() < 0.1, "{rule} {counts:?}: column {x} decoded as {v}");
            }
        }
        assert!(valid >= 1020, "{rule} {counts:?}: {valid} of 1024 columns decoded");
    }
}

#[test]
fn inconsistent_counts_are_refused_in_the_flags_terms() {
    let tmp = tempfile::tempdir().expect("temp");
    let out = tmp.path().join("out");
    for (rule, counts, want) in [
        ("heterodyne", "59,64,71", "--counts 59,64,71: heterodyne 59, 64, 71 → 5, 7 → 2: the chain of beats ends at 2"),
        ("number-theoretic", "60,64,70", "--counts 60,64,70: number-theoretic 60, 64, 70: no two counts are coprime"),
        ("heterodyne", "64", "--counts 64: heterodyne 64: needs at least 2 fringe counts"),
    ] {
        let res = lumetric(&[
            "patterns",
            "--codec",
            "phase",
            "--axes",
            "x",
            "--unwrap",
            rule,
            "--counts",
            counts,
            "--out",
            s(&out),
        ]);
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(res.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(want), "{err} lacks {want}");
        assert!(!out.exists());
        let res = lumetric(&[
            "simulate",
            "--codec",
            "phase",
            "--scene",
            "small",
            "--unwrap",
            rule,
            "--counts",
            counts,
            "--out",
            s(&out),
        ]);
        let err = String::from_utf8_lossy(&res.stderr);
        assert_eq!(res.status.code(), Some(1), "{err}");
        assert!(err.contains("--counts"), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn simulated_heterodyne_and_number_theoretic_captures_decode_to_the_true_columns() {
    for (rule, counts) in [("heterodyne", "59,64,70"), ("number-theoretic", "7,8,64")] {
        let tmp = tempfile::tempdir().expect("temp");
        let cap = tmp.path().join("cap");
        ok(&lumetric(&[
            "simulate",
            "--scene",
            "small",
            "--codec",
            "phase",
            "--steps",
            "6",
            "--unwrap",
            rule,
            "--counts",
            counts,
            "--out",
            s(&cap),
        ]));
        let dec = tmp.path().join("dec");
        ok(&lumetric(&["decode", s(&cap), "--out", s(&dec)]));
        let px = lumetric::io::read_tiff_f32(&dec.join("proj_x.tiff")).expect("proj_x");
        let truth = lumetric::io::read_tiff_f32(&cap.join("truth_proj_x.tiff")).expect("truth");
        let (mut valid, mut wrong) = (0, 0);
        for (v, t) in px.as_slice().iter().zip(truth.as_slice()) {
            if v.is_finite() && t.is_finite() {
                valid += 1;
                // Half a period of the finest count (1024 / 70 px): a wrong fringe order.
                wrong += usize::from((v - t).abs() > 7.0);
            }
        }
        assert!(valid > 20_000, "{rule}: {valid} valid");
        assert!(wrong * 1000 <= valid, "{rule}: {wrong} of {valid} valid pixels off by a fringe");
    }
}
