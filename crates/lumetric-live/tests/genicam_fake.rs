//! GenICam through Aravis against Aravis's simulated GigE Vision camera
//! (`arv-fake-gv-camera-0.8` on the loopback interface): frames, sizes, pixel
//! format, timestamps, triggers, and a 42-frame Gray scan through the scan loop.
//!
//! One fake camera at a time (they share GigE Vision's port): `common::start_fake` serialises
//! the threads of a test process and, through an `flock` on a file in the temp folder, the
//! test processes (this crate's and the CLI's may run at once).
//! Needs aravis-tools (scripts/setup_live.sh); skips with a one-line reason without it.
#![cfg(feature = "aravis")]

mod common;

use std::time::Duration;

use common::start_fake;
use lumetric::frames::Frame;
use lumetric::image::Image;
use lumetric_live::genicam::GenicamCamera;
use lumetric_live::{Camera, LiveError, LiveRig, PixelFormat, Projector, Trigger, TriggerChoice};

fn open_fake(format: Option<PixelFormat>) -> GenicamCamera {
    open_fake_with(format, &TriggerChoice::Auto, lumetric_live::genicam::DEFAULT_TIMEOUT)
}

/// Opens the fake camera once it answers (and once the previous opener's control has
/// been released).
fn open_fake_with(format: Option<PixelFormat>, trigger: &TriggerChoice, timeout: Duration) -> GenicamCamera {
    let mut last = String::new();
    for _ in 0..50 {
        match GenicamCamera::open_with(None, format, trigger, timeout) {
            Ok(c) => return c,
            Err(e) => last = e.to_string(),
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("the fake camera did not appear: {last}");
}

/// A projector that only checks sizes (the fake camera sees its own test pattern).
struct Blind((u32, u32));

impl Projector for Blind {
    fn size(&self) -> (u32, u32) {
        self.0
    }
    fn show(&mut self, _: &Image<u8>) -> Result<(), lumetric_live::LiveError> {
        Ok(())
    }
    fn settle(&self) -> Duration {
        Duration::ZERO
    }
    fn describe(&self) -> String {
        "no projector".into()
    }
}

#[test]
fn fake_gige_camera_opens_with_its_size_format_exposure_and_gain() {
    let Some(_fake) = start_fake() else { return };
    let mut cam = open_fake(Some(PixelFormat::Mono8));
    assert!(cam.describe().contains("GenICam"), "{}", cam.describe());
    let (w, h) = cam.size().unwrap();
    assert!(w >= 64 && h >= 64, "{w}x{h}");
    assert_eq!(cam.pixel_format(), PixelFormat::Mono8);
    let e0 = cam.exposure_us().expect("the fake camera has ExposureTime");
    cam.set_exposure_us(e0 * 2.0).unwrap();
    assert!((cam.exposure_us().unwrap() - e0 * 2.0).abs() < 1e-6 * e0.max(1.0));
    assert_eq!(cam.settings()["pixel_format"], "Mono8");
    drop(cam);
    let cam = open_fake(Some(PixelFormat::Mono16));
    assert_eq!(cam.pixel_format(), PixelFormat::Mono16);
}

#[test]
fn fake_gige_camera_frames_timestamps_and_a_gray_scan() {
    let Some(_fake) = start_fake() else { return };
    let mut cam = open_fake(Some(PixelFormat::Mono8));
    assert_eq!(cam.trigger(), Trigger::Software, "the fake camera has a software trigger");
    assert!(cam.describe().contains("GenICam"), "{}", cam.describe());
    let (w, h) = cam.size().unwrap();
    assert!(w >= 64 && h >= 64, "{w}x{h}");
    assert_eq!(cam.pixel_format(), PixelFormat::Mono8);
    let e0 = cam.exposure_us().expect("the fake camera has ExposureTime");
    cam.set_exposure_us(e0 * 2.0).unwrap();
    assert!((cam.exposure_us().unwrap() - e0 * 2.0).abs() < 1e-6 * e0.max(1.0));
    let mut last = 0u64;
    for k in 0..4 {
        let g = cam.grab().unwrap();
        assert_eq!(g.frame.size(), (w as usize, h as usize));
        let Frame::U8(img) = &g.frame else { panic!("Mono8 gives 8-bit frames") };
        let (lo, hi) = img.as_slice().iter().fold((255u8, 0u8), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi > lo + 50, "frame {k}: the fake camera's test pattern is not constant ({lo}..{hi})");
        assert!(k == 0 || g.timestamp_ns > last, "timestamps increase ({last} then {})", g.timestamp_ns);
        last = g.timestamp_ns;
    }
    drop(cam);

    // A 42-frame Gray set (a 1024x768 projector) through the scan loop.
    let tmp = tempfile::tempdir().unwrap();
    let (pat, out) = (tmp.path().join("patterns"), tmp.path().join("capture"));
    std::fs::create_dir_all(&pat).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    use lumetric::codec::Codec;
    let codec = lumetric::codec::gray::GrayCode::new(1024, 768).unwrap();
    let kinds = codec.frames();
    assert_eq!(kinds.len(), 42);
    let m = lumetric::capture::Manifest::for_gray(&codec, &kinds, true);
    for (e, k) in m.frames.iter().zip(&kinds) {
        lumetric::io::write_png_u8(&pat.join(e.pattern.as_ref().unwrap()), &codec.pattern(k)).unwrap();
    }
    std::fs::write(pat.join("capture.toml"), m.to_toml_string()).unwrap();
    let cam = open_fake(Some(PixelFormat::Mono16));
    let mut rig = LiveRig::new(Blind((1024, 768)), cam, 2);
    let report = lumetric_live::scan::scan_folder(&mut rig, &pat, &out, &mut |_, _| {}).unwrap();
    assert_eq!(report.frames, 42);
    assert_eq!(report.camera_px, [w, h]);
    assert_eq!(report.camera_settings["pixel_format"], "Mono16");
    let ts: Vec<u64> = report.per_frame.iter().map(|f| f.timing.timestamp_ns).collect();
    assert!(ts.windows(2).all(|p| p[1] > p[0]), "timestamps increase");
    let text = std::fs::read_to_string(out.join("capture.toml")).unwrap();
    let back = lumetric::capture::Manifest::parse(&text, "capture.toml").unwrap();
    assert_eq!(back.frames.len(), 42);
    assert_eq!(back.camera.map(|c| c.size), Some([w, h]));
    let cap = lumetric::capture::load_capture(&out, None, lumetric::io::ColorPolicy::Strict).unwrap();
    assert_eq!(cap.frames.len(), 42);
    assert!(matches!(cap.frames, lumetric::frames::FrameStack::U16(_)), "Mono16 frames are 16-bit PNGs");
}

#[test]
fn free_running_frames_start_after_the_grab_and_a_hardware_line_without_pulses_times_out() {
    let Some(_fake) = start_fake() else { return };
    // Free-running (the fake camera streams at 25 Hz): frames queued before a grab are
    // skipped, so consecutive grabs are at least one frame period apart.
    let mut cam = open_fake_with(Some(PixelFormat::Mono8), &TriggerChoice::FreeRun, Duration::from_secs(2));
    assert_eq!(cam.trigger(), Trigger::FreeRun);
    let (w, h) = cam.size().unwrap();
    let mut last = None;
    for _ in 0..3 {
        std::thread::sleep(Duration::from_millis(150));
        let g = cam.grab().unwrap();
        assert_eq!(g.frame.size(), (w as usize, h as usize));
        if let Some(t) = last {
            // 150 ms sleeps: the frame taken is not one queued during the sleep.
            assert!(g.timestamp_ns >= t + 100_000_000, "frames {t} then {} ns", g.timestamp_ns);
        }
        last = Some(g.timestamp_ns);
    }
    drop(cam);

    // A line the camera lacks: the error lists the ones it has.
    let line7 = TriggerChoice::Line("Line7".into());
    let mut e = String::new();
    for _ in 0..50 {
        match GenicamCamera::open_with(None, None, &line7, Duration::from_millis(300)) {
            Ok(_) => panic!("Line7 is not a trigger source of the fake camera"),
            Err(err) => e = err.to_string(),
        }
        if e.contains("TriggerSource") {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(e.contains("TriggerSource Line7") && e.contains("Line0") && e.contains("Software"), "{e}");

    // Line0 exists on the fake camera but nothing pulses it: the grab waits its timeout
    // and says which camera and line, and the settings record the trigger.
    let mut cam = open_fake_with(None, &TriggerChoice::Line("Line0".into()), Duration::from_millis(300));
    assert_eq!(cam.trigger(), Trigger::Hardware);
    assert_eq!(cam.trigger_line(), Some("Line0"));
    assert_eq!(cam.settings()["trigger_line"], "Line0");
    match cam.grab() {
        Err(LiveError::Timeout { device, timeout_ms }) => {
            assert_eq!(timeout_ms, 300);
            assert!(device.contains("trigger Line0"), "{device}");
        }
        other => panic!("a hardware trigger with no pulse must time out, got {:?}", other.map(|g| g.timestamp_ns)),
    }
}

#[test]
fn the_fake_cameras_port_is_locked_across_processes() {
    if !common::have("flock") {
        println!("skipped: flock (util-linux) is not installed");
        return;
    }
    // Another process (util-linux's flock on the same file) cannot take the port while
    // this one holds it, and can once it is released (waiting: another test process may
    // take its turn first).
    let other = |wait: &str| {
        std::process::Command::new("flock")
            .args(["--exclusive", "--timeout", wait])
            .arg(common::fake_lock_path())
            .arg("true")
            .status()
            .expect("flock runs")
            .success()
    };
    let held = common::lock_port();
    assert!(!other("0"), "a second process took the fake camera's port while it was held");
    drop(held);
    assert!(other("300"), "the port stayed locked after it was released");
}
