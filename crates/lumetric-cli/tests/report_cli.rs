//! `report.html`: which commands write one, that it needs no network, and that the
//! demo's page draws its cloud in headless Chromium (Debian `chromium`, installed by
//! `scripts/setup_checks.sh`; the browser test prints one line and returns where
//! chromium is missing).

mod support;
use support::{lumetric, s};

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lumetric::image::Image;

fn ok(out: &Output) {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
}

/// The files the folder's record lists.
fn recorded(dir: &Path) -> Vec<String> {
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("lumetric-files.json")).expect("record")).expect("record JSON");
    v["files"].as_array().expect("files").iter().map(|f| f.as_str().expect("name").to_string()).collect()
}

/// Every `src="…"` and `href="…"` value of the page.
fn links(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap_or(rest.len());
            out.push(rest[..end.min(64)].to_string());
            rest = &rest[end..];
        }
    }
    out
}

/// The page in `dir`: present, recorded, offline (no URL with a scheme other than
/// `data:`, every relative link a file of the folder), naming `command`.
fn check_report(dir: &Path, command: &str) -> String {
    let path = dir.join("report.html");
    let html = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(recorded(dir).contains(&"report.html".to_string()), "{}: report.html not in the record", dir.display());
    // ':' is not a base64 character, so no embedded data can contain these.
    for scheme in ["http:", "https:", "ftp:", "//cdn", "file:"] {
        assert!(!html.contains(scheme), "{}: the page names {scheme}", dir.display());
    }
    for l in links(&html) {
        if l.starts_with("data:image/png;base64,") {
            continue;
        }
        assert!(
            !l.contains(':') && !l.contains('/') && !l.is_empty(),
            "{}: link {l:?} leaves the folder",
            dir.display()
        );
        assert!(dir.join(&l).is_file(), "{}: link {l:?} names no file", dir.display());
    }
    assert!(html.contains(&format!("<h1>lumetric {command}</h1>")), "{}: no title for {command}", dir.display());
    html
}

/// A 5-view integral set of 96×64 on a 1 cm rail looking at a textured plane at 50 m
/// (the texture of integral_cli.rs; 2 px of disparity per step); returns the manifest.
fn integral_set(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).expect("mkdir");
    let tex = |x: f64, y: f64| {
        0.5 + 0.25 * (0.21 * x + 0.6 * (0.033 * y).sin()).sin() * (0.17 * y + 0.4).cos()
            + 0.2 * (0.047 * x - 0.061 * y).sin()
    };
    let mut toml = "focal_mm = 50\npixel_pitch_um = 5\nreference = 2\n".to_string();
    for k in 0..5 {
        let x_m = (k as f64 - 2.0) * 0.01;
        let name = format!("view_{k}.png");
        let img = Image::from_fn(96, 64, |u, v| (tex(u as f64 + x_m * 200.0, v as f64) * 255.0).round() as u8);
        lumetric::io::image_io::write_png_u8(&dir.join(&name), &img).expect("png");
        toml.push_str(&format!("\n[[view]]\nimage = \"{name}\"\nx_m = {x_m}\n"));
    }
    let m = dir.join("manifest.toml");
    std::fs::write(&m, toml).expect("manifest");
    m
}

/// The commands that write results each leave a report.html; the two whose outputs are
/// inputs of a later step (patterns, simulate) do not.
#[test]
fn every_result_command_writes_a_report() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let p = |n: &str| tmp.path().join(n);

    ok(&lumetric(&["patterns", "--out", s(&p("pat"))]));
    ok(&lumetric(&["simulate", "--scene", "small", "--out", s(&p("cap"))]));
    for no in ["pat", "cap"] {
        assert!(!p(no).join("report.html").exists(), "{no}: an input folder got a report");
        assert!(!recorded(&p(no)).contains(&"report.html".to_string()));
    }

    ok(&lumetric(&["decode", s(&p("cap")), "--out", s(&p("dec"))]));
    let h = check_report(&p("dec"), "decode");
    assert!(
        h.contains("alt=\"status_preview.png\" src=\"data:image/png;base64,iVBORw0KGgo"),
        "decode: no inline preview"
    );
    assert!(h.contains("<h2>Text outputs</h2>") && h.contains("capture.toml"), "decode: capture.toml not shown");

    let rig = p("cap").join("rig.toml");
    ok(&lumetric(&["reconstruct", s(&p("dec")), "--rig", s(&rig), "--out", s(&p("rec"))]));
    let h = check_report(&p("rec"), "reconstruct");
    assert!(h.contains("<h2>Summary: <a href=\"reconstruct.json\">"), "reconstruct: its JSON is not summarised");
    assert!(h.contains("id=\"pts-xyz\">") && h.contains("id=\"mesh-tri\">"), "reconstruct: no 3D data");
    assert!(
        h.contains("points of <a href=\"cloud.ply\">cloud.ply</a>"),
        "reconstruct: the view does not name cloud.ply"
    );
    assert!(h.contains("Coordinates in mm"), "reconstruct: no unit");

    ok(&lumetric(&["calibrate", "response", "--simulate", "--out", s(&p("cal"))]));
    check_report(&p("cal"), "calibrate response");

    let m = integral_set(&p("set"));
    ok(&lumetric(&["integral", "reconstruct", s(&m), "--range-m", "50", "--out", s(&p("irec"))]));
    let h = check_report(&p("irec"), "integral reconstruct");
    assert!(h.contains("<h2>Previews</h2>"), "integral: no previews");
    ok(&lumetric(&["integral", "rangemap", s(&m), "--z-range", "30,100", "--out", s(&p("imap"))]));
    let h = check_report(&p("imap"), "integral rangemap");
    assert!(h.contains("points of <a href=\"rangemap.ply\">rangemap.ply</a>"), "rangemap: no 3D view");

    ok(&lumetric(&["demo", "--hdr", "--out", s(&p("hdr"))]));
    check_report(&p("hdr"), "demo --hdr");

    // A second run into the same folder replaces the page (and keeps it recorded).
    std::fs::write(p("dec").join("report.html"), "stale").expect("write");
    ok(&lumetric(&["decode", s(&p("cap")), "--out", s(&p("dec"))]));
    assert_ne!(std::fs::read_to_string(p("dec").join("report.html")).expect("page"), "stale");
    check_report(&p("dec"), "decode");
}

/// The browser: `LUMETRIC_CHROMIUM`, else `chromium` (Debian's, from `scripts/setup_checks.sh`) on PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("LUMETRIC_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let c = dir.join(name);
            if c.is_file() {
                return Some(c);
            }
        }
    }
    None
}

fn headless(browser: &Path, profile: &Path, extra: &[&str], page: &Path) -> Output {
    Command::new(browser)
        .args([
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--hide-scrollbars",
            "--no-first-run",
            "--disable-extensions",
            "--window-size=1280,900",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs")
}

/// The viewer's canvas in a screenshot (the longest run of rows, and then of columns,
/// that are at least a fifth its background #20242a) and how many of its pixels are
/// something else (drawn points): `(canvas pixels, drawn pixels)`.
fn drawn_pixels(png: &Path) -> (usize, usize) {
    let img = image::open(png).expect("screenshot reads").to_rgb8();
    let (w, h) = img.dimensions();
    let bg = [0x20u8, 0x24, 0x2a];
    let is_bg = |x: u32, y: u32| img.get_pixel(x, y).0.iter().zip(bg).all(|(a, b)| a.abs_diff(b) <= 2);
    // The longest run of indices where `pred` holds.
    let longest = |n: u32, pred: &dyn Fn(u32) -> bool| {
        let (mut best, mut start) = ((0, 0), None);
        for i in 0..=n {
            match (i < n && pred(i), start) {
                (true, None) => start = Some(i),
                (false, Some(s0)) => {
                    if i - s0 > best.1 - best.0 {
                        best = (s0, i);
                    }
                    start = None;
                }
                _ => {}
            }
        }
        best
    };
    let (y0, y1) = longest(h, &|y| (0..w).filter(|&x| is_bg(x, y)).count() * 5 >= w as usize);
    let (x0, x1) = longest(w, &|x| (y0..y1).filter(|&y| is_bg(x, y)).count() * 5 >= (y1 - y0) as usize);
    assert!(x1 > x0 + 200 && y1 > y0 + 200, "no viewer in the screenshot ({x0},{y0})-({x1},{y1})");
    let (mut area, mut drawn) = (0, 0);
    for y in y0..y1 {
        for x in x0..x1 {
            area += 1;
            let p = img.get_pixel(x, y).0;
            if p.iter().zip(bg).map(|(&a, b)| u32::from(a.abs_diff(b))).sum::<u32>() > 40 {
                drawn += 1;
            }
        }
    }
    (area, drawn)
}

/// `lumetric demo`'s report.html, opened offline in headless Chromium, draws the cloud.
#[test]
fn demo_report_draws_its_cloud_in_headless_chromium() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("demo");
    ok(&lumetric(&["demo", "--out", s(&out)]));
    let html = check_report(&out, "demo");
    // The page states how many of the cloud's points it shows: the count in the PLY header.
    let ply = std::fs::read(out.join("cloud.ply")).expect("cloud.ply");
    let header = String::from_utf8_lossy(&ply[..ply.len().min(4096)]).into_owned();
    let total: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
        .expect("element vertex N in cloud.ply");
    let digits = total.to_string();
    let mut grouped = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            grouped.push(',');
        }
        grouped.push(c);
    }
    let stated = format!("of the {grouped} points of <a href=\"cloud.ply\">cloud.ply</a> (1 point in ");
    assert!(html.contains(&stated), "demo: the decimation is not stated ({stated})");
    assert!(html.contains("Surface: <a href=\"mesh.ply\">mesh.ply</a>, simplified for display"), "demo: no surface");
    let Some(browser) = chromium() else {
        println!("skipped: no chromium on PATH (bash scripts/setup_checks.sh installs Debian chromium)");
        return;
    };
    let page = out.join("report.html");
    let profile = tmp.path().join("profile");

    // The page has run its script and drawn: the viewer marks the body with the count.
    let dom = headless(&browser, &profile, &["--dump-dom", "--virtual-time-budget=20000"], &page);
    let dom_text = String::from_utf8_lossy(&dom.stdout);
    let drawn: usize = dom_text
        .split("data-drawn=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the page never drew; chromium said: {}", String::from_utf8_lossy(&dom.stderr)));
    assert!(drawn > 50_000, "only {drawn} drawn");
    assert!(dom_text.contains("triangles</title>") || dom_text.contains("points</title>"), "title not updated");

    let shot = tmp.path().join("shot.png");
    let arg = format!("--screenshot={}", shot.display());
    let r = headless(&browser, &profile, &[&arg, "--virtual-time-budget=20000"], &page);
    assert!(shot.is_file(), "no screenshot: {}", String::from_utf8_lossy(&r.stderr));
    let (area, lit) = drawn_pixels(&shot);
    println!("viewer region {area} px, {lit} drawn ({:.1} %)", 100.0 * lit as f64 / area as f64);
    assert!(lit * 10 > area, "the scene covers only {lit} of {area} viewer pixels");
    if let Some(keep) = std::env::var_os("LUMETRIC_REPORT_SCREENSHOT") {
        std::fs::copy(&shot, keep).expect("copy screenshot");
    }

    // Control: the same page without its points leaves the viewer empty, so the count
    // above measures the drawing and not the page around it.
    let start = html.find("id=\"pts-xyz\">").expect("points block") + "id=\"pts-xyz\">".len();
    let end = start + html[start..].find('<').expect("block end");
    let empty = out.join("empty.html");
    let stripped = format!("{}{}", &html[..start], &html[end..]).replace("id=\"mesh-tri\">", "id=\"unused\">");
    std::fs::write(&empty, stripped).expect("write");
    let shot2 = tmp.path().join("empty.png");
    let arg = format!("--screenshot={}", shot2.display());
    headless(&browser, &profile, &[&arg, "--virtual-time-budget=20000"], &empty);
    let (area2, lit2) = drawn_pixels(&shot2);
    assert!(lit2 * 200 < area2, "an empty viewer shows {lit2} of {area2} pixels drawn");
}
