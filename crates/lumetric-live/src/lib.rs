//! Live scanning: put patterns on a real projector, take frames from a real camera,
//! and write capture folders that `lumetric decode` reads unchanged.
//!
//! - [`Projector`] shows one pattern and returns once it is on the screen;
//!   [`Camera`] takes one frame with a timestamp. [`LiveRig`] pairs any projector
//!   with any camera and implements the library's [`lumetric::hw::ProCam`].
//! - [`scan::scan_folder`] projects every pattern of a pattern folder (written by
//!   `lumetric patterns`), captures, and writes frames, `capture.toml` and `scan.json`
//!   (camera settings, per-frame timestamps and latencies).
//! - Devices: [`virtual_rig`] (the simulator, no hardware), [`command::CommandCamera`]
//!   (a user's capture tool per frame), `window` (feature `window`: a full-screen
//!   projector window), `genicam` (feature `aravis`) and `v4l2` (feature `v4l2`); [`convert`] has the
//!   GenICam and V4L2 pixel-format conversions, [`devices`] lists what is found.
//!
//! The core library stays device-free: everything that talks to hardware is here.
#![deny(missing_docs)]

use std::time::Duration;

use lumetric::frames::Frame;
use lumetric::image::Image;

pub mod command;
pub mod convert;
pub mod devices;
#[cfg(feature = "aravis")]
pub mod genicam;
pub mod rig;
pub mod scan;
#[cfg(feature = "v4l2")]
pub mod v4l2;
pub mod virtual_rig;
#[cfg(feature = "window")]
pub mod window;
pub mod xwd;

pub use rig::{FrameTiming, LiveRig};

/// An error from a live device or the scan loop.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The device failed; the text names it.
    #[error("{0}")]
    Device(String),
    /// A frame did not arrive in time (the scan loop retries these).
    #[error("{device}: no frame within {timeout_ms} ms")]
    Timeout {
        /// The device, as the user named it.
        device: String,
        /// The time waited, ms.
        timeout_ms: u64,
    },
    /// The device cannot do what was asked.
    #[error("{device} has no {what} control")]
    Unsupported {
        /// The device.
        device: String,
        /// What it lacks (e.g. "exposure").
        what: String,
    },
    /// A pattern of the wrong size for the projector.
    #[error("pattern {name} is {got_w}x{got_h}, the projector is {want_w}x{want_h}")]
    PatternSize {
        /// The pattern's file (or index).
        name: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// Projector width.
        want_w: u32,
        /// Projector height.
        want_h: u32,
    },
    /// A file could not be read or written.
    #[error("{path}: {why}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        why: String,
    },
    /// An error of the core library.
    #[error(transparent)]
    Hw(#[from] lumetric::hw::HwError),
    /// A size over the limits policy.
    #[error(transparent)]
    Limit(#[from] lumetric::limits::LimitError),
}

impl From<LiveError> for lumetric::hw::HwError {
    fn from(e: LiveError) -> Self {
        match e {
            LiveError::Hw(h) => h,
            LiveError::Limit(l) => lumetric::hw::HwError::Limit(l),
            other => lumetric::hw::HwError::Device(other.to_string()),
        }
    }
}

/// A camera's pixel format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PixelFormat {
    /// 8 bits per pixel.
    Mono8,
    /// 12 significant bits in 16-bit samples (0..=4095).
    Mono12,
    /// 16 bits per pixel.
    Mono16,
}

impl PixelFormat {
    /// The largest sample value of the format.
    #[must_use]
    pub fn max_value(self) -> u32 {
        match self {
            PixelFormat::Mono8 => 255,
            PixelFormat::Mono12 => 4095,
            PixelFormat::Mono16 => 65535,
        }
    }

    /// The GenICam name (`Mono8`, `Mono12`, `Mono16`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Mono8 => "Mono8",
            PixelFormat::Mono12 => "Mono12",
            PixelFormat::Mono16 => "Mono16",
        }
    }

    /// Parses a GenICam name, case-insensitively.
    pub fn parse(s: &str) -> Result<Self, LiveError> {
        match s.to_ascii_lowercase().as_str() {
            "mono8" => Ok(PixelFormat::Mono8),
            "mono12" => Ok(PixelFormat::Mono12),
            "mono16" => Ok(PixelFormat::Mono16),
            _ => Err(LiveError::Device(format!("pixel format \"{s}\": expected Mono8, Mono12 or Mono16"))),
        }
    }
}

/// How the camera is told to take a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Trigger {
    /// The camera streams; `grab` takes the next frame that starts after the call.
    FreeRun,
    /// `grab` sends a software trigger and waits for that frame.
    Software,
    /// A hardware line (e.g. the projector's sync out) triggers the camera.
    Hardware,
}

/// The trigger a scan asks a GenICam camera for (`lumetric scan --trigger`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TriggerChoice {
    /// The software trigger where the camera has one, else free-running.
    Auto,
    /// Free-running: each grab takes the first frame that starts after the call.
    FreeRun,
    /// `TriggerMode On`, `TriggerSource Software`, `TriggerSoftware` executed per grab.
    Software,
    /// `TriggerMode On`, `TriggerSource` this GenICam line (e.g. `Line0`, wired to a
    /// photodiode or the projector's sync out): each grab waits for the next triggered
    /// frame that starts after the call.
    Line(String),
}

impl TriggerChoice {
    /// Parses `auto`, `free-run`, `software` or a line `lineN` (case-insensitive;
    /// the line is kept in GenICam's spelling `LineN`).
    pub fn parse(s: &str) -> Result<Self, LiveError> {
        let l = s.to_ascii_lowercase();
        match l.as_str() {
            "auto" => return Ok(Self::Auto),
            "free-run" | "freerun" => return Ok(Self::FreeRun),
            "software" => return Ok(Self::Software),
            _ => {}
        }
        match l.strip_prefix("line") {
            Some(n) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => Ok(Self::Line(format!("Line{n}"))),
            _ => Err(LiveError::Device(format!(
                "trigger \"{s}\": expected auto, free-run, software or a hardware line such as Line0"
            ))),
        }
    }
}

/// One camera frame and when it was taken.
#[derive(Debug, Clone)]
pub struct Grabbed {
    /// The frame.
    pub frame: Frame,
    /// The frame's timestamp, ns: the camera's clock where it has one, else the host's
    /// monotonic clock since the camera was opened.
    pub timestamp_ns: u64,
}

/// A key the operator pressed in a window of the projector during a calibration walk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PreviewKey {
    /// Space or Enter: keep this pose.
    Accept,
    /// Backspace or R: drop it and try again.
    Reject,
    /// Escape or Q (or closing the preview window): stop and calibrate.
    Finish,
}

/// A projector: shows one pattern at a time, pixel for pixel.
pub trait Projector {
    /// `(width, height)` in pixels.
    fn size(&self) -> (u32, u32);
    /// Shows `pattern` (exactly the projector's size) and returns only once it is
    /// presented (the display confirmed the frame).
    fn show(&mut self, pattern: &Image<u8>) -> Result<(), LiveError>;
    /// How long to wait after [`Projector::show`] returned before the camera is
    /// triggered (the display's latency and the panel's response).
    fn settle(&self) -> Duration;
    /// A one-line description (backend, display, mode).
    fn describe(&self) -> String;
    /// Shows `rgb` (`width`×`height` pixels, 3 bytes each, row-major) in a preview window
    /// for the operator, beside the projector's; `false` when this projector has none
    /// (the default).
    fn show_preview(&mut self, rgb: &[u8], width: usize, height: usize) -> Result<bool, LiveError> {
        let _ = (rgb, width, height);
        Ok(false)
    }
    /// The next key pressed in the projector's windows, waiting up to `wait`; `None`
    /// when none was (always, by default).
    fn take_key(&mut self, wait: Duration) -> Result<Option<PreviewKey>, LiveError> {
        let _ = wait;
        Ok(None)
    }
}

/// A camera: takes one frame at a time.
pub trait Camera {
    /// `(width, height)` in pixels, or `None` while it is not known (a command camera
    /// knows its size from the first file it reads).
    fn size(&self) -> Option<(u32, u32)>;
    /// The pixel format of the frames.
    fn pixel_format(&self) -> PixelFormat;
    /// The exposure time, µs, or `None` without exposure control.
    fn exposure_us(&self) -> Option<f64> {
        None
    }
    /// Sets the exposure time, µs.
    fn set_exposure_us(&mut self, us: f64) -> Result<(), LiveError> {
        let _ = us;
        Err(LiveError::Unsupported { device: self.describe(), what: "exposure".into() })
    }
    /// The analogue gain, dB, or `None` without gain control.
    fn gain_db(&self) -> Option<f64> {
        None
    }
    /// Sets the gain, dB.
    fn set_gain_db(&mut self, db: f64) -> Result<(), LiveError> {
        let _ = db;
        Err(LiveError::Unsupported { device: self.describe(), what: "gain".into() })
    }
    /// The trigger mode.
    fn trigger(&self) -> Trigger;
    /// Sets the trigger mode (the default accepts only the current one).
    fn set_trigger(&mut self, trigger: Trigger) -> Result<(), LiveError> {
        if trigger == self.trigger() {
            Ok(())
        } else {
            Err(LiveError::Unsupported { device: self.describe(), what: format!("{trigger:?} trigger") })
        }
    }
    /// Takes one frame that starts after this call.
    fn grab(&mut self) -> Result<Grabbed, LiveError>;
    /// A one-line description (backend, model, serial).
    fn describe(&self) -> String;
    /// The settings to record with a scan (exposure, gain, format, trigger, …).
    fn settings(&self) -> serde_json::Value {
        serde_json::json!({
            "camera": self.describe(),
            "camera_px": self.size(),
            "pixel_format": self.pixel_format().name(),
            "exposure_us": self.exposure_us(),
            "gain_db": self.gain_db(),
            "trigger": format!("{:?}", self.trigger()),
        })
    }
}

impl<P: Projector + ?Sized> Projector for Box<P> {
    fn size(&self) -> (u32, u32) {
        (**self).size()
    }
    fn show(&mut self, pattern: &Image<u8>) -> Result<(), LiveError> {
        (**self).show(pattern)
    }
    fn settle(&self) -> Duration {
        (**self).settle()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn show_preview(&mut self, rgb: &[u8], width: usize, height: usize) -> Result<bool, LiveError> {
        (**self).show_preview(rgb, width, height)
    }
    fn take_key(&mut self, wait: Duration) -> Result<Option<PreviewKey>, LiveError> {
        (**self).take_key(wait)
    }
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn size(&self) -> Option<(u32, u32)> {
        (**self).size()
    }
    fn pixel_format(&self) -> PixelFormat {
        (**self).pixel_format()
    }
    fn exposure_us(&self) -> Option<f64> {
        (**self).exposure_us()
    }
    fn set_exposure_us(&mut self, us: f64) -> Result<(), LiveError> {
        (**self).set_exposure_us(us)
    }
    fn gain_db(&self) -> Option<f64> {
        (**self).gain_db()
    }
    fn set_gain_db(&mut self, db: f64) -> Result<(), LiveError> {
        (**self).set_gain_db(db)
    }
    fn trigger(&self) -> Trigger {
        (**self).trigger()
    }
    fn set_trigger(&mut self, trigger: Trigger) -> Result<(), LiveError> {
        (**self).set_trigger(trigger)
    }
    fn grab(&mut self) -> Result<Grabbed, LiveError> {
        (**self).grab()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn settings(&self) -> serde_json::Value {
        (**self).settings()
    }
}

#[cfg(test)]
mod tests {
    use super::TriggerChoice;

    #[test]
    fn trigger_choices_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!(TriggerChoice::parse("AUTO").unwrap(), TriggerChoice::Auto);
        assert_eq!(TriggerChoice::parse("free-run").unwrap(), TriggerChoice::FreeRun);
        assert_eq!(TriggerChoice::parse("Software").unwrap(), TriggerChoice::Software);
        assert_eq!(TriggerChoice::parse("line0").unwrap(), TriggerChoice::Line("Line0".into()));
        assert_eq!(TriggerChoice::parse("Line12").unwrap(), TriggerChoice::Line("Line12".into()));
        for bad in ["line", "lineX", "hardware", ""] {
            let e = TriggerChoice::parse(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("\"{bad}\"")) && e.contains("Line0"), "{e}");
        }
    }
}
