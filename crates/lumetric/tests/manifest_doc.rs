//! Every ```toml block of every `docs/*.md` is a complete capture manifest: it
//! parses, its codec's patterns seen by a synthetic camera (identity mapping,
//! sub-sampled for large projectors, 80 % gain + 20 grey levels) are written as
//! a capture folder with the block as its `capture.toml`, the folder loads, and
//! every pixel decodes to its exact projector column (and row).

use std::path::{Path, PathBuf};

use lumetric::capture::load::load_capture_with;
use lumetric::capture::manifest::{Layout, Manifest};
use lumetric::codec::{AnyCodec, Codec, Status};
use lumetric::image::Image;
use lumetric::io::ColorPolicy;

fn docs_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs"))
}

/// `(file, index, text)` of every ```toml block in docs/*.md.
fn toml_blocks() -> Vec<(String, usize, String)> {
    let mut out = Vec::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(docs_dir())
        .expect("docs/ exists")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    files.sort();
    for f in files {
        let text = std::fs::read_to_string(&f).expect("doc reads");
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let mut rest = text.as_str();
        let mut i = 0;
        while let Some(start) = rest.find("```toml\n") {
            let body = &rest[start + 8..];
            let end = body.find("\n```").expect("a closed ```toml block");
            out.push((name.clone(), i, body[..end + 1].to_string()));
            rest = &body[end + 4..];
            i += 1;
        }
    }
    out
}

/// The coordinate a pixel seeing projector pixel `x` decodes to: `x`, or the
/// centre of its Gray block for a Gray code on blocks.
fn expected(codec: &AnyCodec, x: u32, size: u32) -> f32 {
    match codec {
        AnyCodec::Gray(g) if g.block_px() > 1 => {
            let k = g.block_px();
            let first = x / k * k;
            let last = (first + k - 1).min(size - 1);
            (first + last) as f32 / 2.0
        }
        _ => x as f32,
    }
}

fn decode_example(dir: &Path, label: &str, text: &str) -> usize {
    let m = Manifest::parse(text, label).unwrap_or_else(|e| panic!("{label}: {e}"));
    let codec = m.codec().unwrap_or_else(|e| panic!("{label}: {e}"));
    let kinds = m.kinds().unwrap();
    let (pw, ph) = codec.projector_size();
    let (sx, sy) = ((pw / 240).max(1), (ph / 240).max(1));
    let (cw, ch) = (pw.div_ceil(sx) as usize, ph.div_ceil(sy) as usize);
    std::fs::create_dir_all(dir).unwrap();
    for (entry, kind) in m.frames.iter().zip(&kinds) {
        let pat = codec.pattern(kind);
        let img =
            Image::from_fn(cw, ch, |i, j| (f32::from(pat[(i * sx as usize, j * sy as usize)]) * 0.8 + 20.0) as u8);
        let path = dir.join(&entry.file);
        lumetric::io::write_png_u8(&path, &img).unwrap_or_else(|e| panic!("{label}: {e}"));
    }
    std::fs::write(dir.join("capture.toml"), text).unwrap();
    let cap = load_capture_with(dir, None, ColorPolicy::Strict, false).unwrap_or_else(|e| panic!("{label}: {e}"));
    let corr = codec.decode(&cap.frames, &cap.kinds).unwrap_or_else(|e| panic!("{label}: {e}"));
    assert_eq!(corr.valid_count(), cw * ch, "{label}: {:?}", corr.status_counts());
    let mut checked = 0;
    for (coord, step, size, along_x) in [(&corr.proj_x, sx, pw, true), (&corr.proj_y, sy, ph, false)] {
        let Some(coord) = coord else { continue };
        for j in 0..ch {
            for i in 0..cw {
                let x = if along_x { i } else { j } as u32 * step;
                let want = expected(&codec, x, size);
                let got = coord[(i, j)];
                assert!((got - want).abs() < 0.5, "{label}: pixel ({i}, {j}) sees {x}, decodes to {got}, want {want}");
                assert_eq!(corr.status[(i, j)], Status::Valid as u8);
                checked += 1;
            }
        }
    }
    assert!(checked > 0, "{label}: no coordinate decoded");
    checked
}

#[test]
fn every_toml_example_in_the_docs_parses_and_decodes_exactly() {
    let blocks = toml_blocks();
    assert!(blocks.len() >= 7, "only {} toml blocks in docs/", blocks.len());
    let tmp = tempfile::tempdir().unwrap();
    for (file, i, text) in &blocks {
        let label = format!("{file} example {i} ({})", text.lines().next().unwrap_or(""));
        let n = decode_example(&tmp.path().join(format!("{file}-{i}")), &label, text);
        println!("{label}: {n} coordinates exact");
    }
}

#[test]
fn the_layout_examples_are_the_manifests_the_layouts_stand_for() {
    let blocks = toml_blocks();
    let find = |needle: &str| {
        blocks.iter().find(|b| b.2.lines().next().is_some_and(|l| l.contains(needle))).map(|b| b.2.clone())
    };
    let slm = find("--layout slmaster-sinus-cgc").expect("an SLMaster layout example");
    let files: Vec<String> = (0..18).map(|i| format!("{i}.bmp")).collect();
    let want = Layout::SlmasterSinusCgc.manifest(&files).unwrap();
    assert_eq!(Manifest::parse(&slm, "doc").unwrap(), want);
    let ocv = find("--layout opencv-graycode --projector 16x8").expect("an OpenCV layout example");
    let files: Vec<String> = (0..16).map(|i| format!("graycode_{i:02}.png")).collect();
    let want = Layout::OpenCvGrayCode { width: 16, height: 8 }.manifest(&files).unwrap();
    assert_eq!(Manifest::parse(&ocv, "doc").unwrap(), want);
}

#[test]
fn a_frame_the_codec_does_not_use_is_refused_naming_the_entry() {
    let blocks = toml_blocks();
    let hyb =
        blocks.iter().find(|b| b.2.contains("--period-px 16 --block-px 8")).expect("the hybrid example").2.clone();
    // An inverse of a bit past the code, and a row frame in a columns-only capture.
    for (extra, why) in [
        ("kind = \"gray\"\naxis = \"x\"\nbit = 3\ninverse = true", "the Gray code along x has bits 0..3"),
        ("kind = \"phase\"\naxis = \"y\"\nperiods = 1\nstep = 0\nsteps = 3", "the codec does not code rows (y)"),
    ] {
        let text = format!("{hyb}\n[[frame]]\nfile = \"extra.png\"\n{extra}\n");
        let e = Manifest::parse(&text, "capture.toml").unwrap().codec().unwrap_err().to_string();
        assert!(e.starts_with("frame[6]: a ") && e.ends_with(why), "{e}");
    }
    // The hybrid's own keys are checked in the manifest's terms.
    for (key, want) in [
        ("block_px = 8", "codec.block_px: not allowed for name = \"sinus-cgc\""),
        ("shift_sign = 2", "codec.shift_sign: 2, expected 1 or -1"),
        ("phase_origin_px = nan", "codec.phase_origin_px: NaN is not a number"),
    ] {
        let legacy = blocks.iter().find(|b| b.2.contains("name = \"sinus-cgc\"")).expect("the alias example").2.clone();
        let text = legacy.replace("gray_bits = 2", &format!("gray_bits = 2\n{key}"));
        let e = Manifest::parse(&text, "c.toml").unwrap_err().to_string();
        assert!(e.starts_with(&format!("c.toml: {want}")), "{e}");
    }
    let gray = blocks.iter().find(|b| b.2.contains("--codec gray --projector 16x8")).expect("gray example").2.clone();
    let e = Manifest::parse(&gray.replace("rows = true", "rows = true\nshift_sign = -1"), "c.toml").unwrap_err();
    assert!(e.to_string().contains("codec.shift_sign: not allowed for name = \"gray\""), "{e}");
    let e = Manifest::parse(&hyb.replace("block_px = 8", "block_px = 5"), "c.toml").unwrap().codec().unwrap_err();
    assert!(
        e.to_string().contains("codec.block_px: 5, expected a Gray block width that divides period_px = 16"),
        "{e}"
    );
}
