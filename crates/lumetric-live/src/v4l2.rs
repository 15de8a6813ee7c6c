//! V4L2 cameras (UVC webcams and the like) through the `v4l` crate (feature `v4l2`).
//!
//! Opens `/dev/videoN`, negotiates the first format of
//! [`V4l2Format::PREFERENCE`] the device offers (GREY, Y16, YUYV, MJPEG) at its current
//! size, turns auto exposure off and sets `exposure_absolute` (units of 100 µs) where the
//! device has those controls, and captures through an mmap stream; buffers become grey
//! frames through [`crate::convert`].
//!
//! A V4L2 stream is free-running: [`Camera::grab`] skips frames whose driver timestamp
//! (the monotonic clock) is before the call, so the frame it returns started after the
//! pattern was shown.

use std::path::Path;
use std::time::Duration;

use v4l::io::traits::CaptureStream;
use v4l::video::Capture;

use crate::convert::V4l2Format;
use crate::{Camera, Grabbed, LiveError, PixelFormat, Trigger};

/// `V4L2_CID_EXPOSURE_AUTO` (camera class base + 1).
const CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// `V4L2_CID_EXPOSURE_ABSOLUTE` (camera class base + 2), units of 100 µs.
const CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// `V4L2_EXPOSURE_MANUAL`.
const EXPOSURE_MANUAL: i64 = 1;
/// Buffers the mmap stream keeps.
const BUFFERS: u32 = 4;

/// How long a grab waits for a frame unless told otherwise.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(2);

/// The one-line error for a device that cannot be opened.
fn open_error(path: &Path, e: &std::io::Error) -> LiveError {
    let why = match e.kind() {
        std::io::ErrorKind::NotFound => "no such device (`lumetric devices` lists the V4L2 cameras found)".to_string(),
        std::io::ErrorKind::PermissionDenied => "permission denied (is the user in the `video` group?)".to_string(),
        _ => e.to_string(),
    };
    LiveError::Device(format!("v4l2: {}: {why}", path.display()))
}

fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    u64::try_from(t.tv_sec)
        .unwrap_or(0)
        .saturating_mul(1_000_000_000)
        .saturating_add(u64::try_from(t.tv_nsec).unwrap_or(0))
}

/// A V4L2 capture device streaming through mmap buffers.
pub struct V4l2Camera {
    device: v4l::Device,
    /// Always `Some` until dropped (see the `Drop` impl).
    stream: Option<v4l::io::mmap::Stream<'static>>,
    name: String,
    format: V4l2Format,
    size: (u32, u32),
    stride: usize,
    exposure: bool,
    timeout: Duration,
}

impl V4l2Camera {
    /// Opens the capture device at `path` (e.g. `/dev/video0`) in the most preferred
    /// format it offers, waiting up to `timeout` per frame.
    pub fn open(path: &Path, timeout: Duration) -> Result<Self, LiveError> {
        let device = v4l::Device::with_path(path).map_err(|e| open_error(path, &e))?;
        let at = |what: &str, e: std::io::Error| LiveError::Device(format!("v4l2: {}: {what}: {e}", path.display()));
        let caps = device.query_caps().map_err(|e| at("VIDIOC_QUERYCAP", e))?;
        if !caps.capabilities.contains(v4l::capability::Flags::VIDEO_CAPTURE) {
            return Err(LiveError::Device(format!(
                "v4l2: {}: {} is not a video capture device (try another /dev/video node)",
                path.display(),
                caps.card
            )));
        }
        let offered: Vec<[u8; 4]> =
            device.enum_formats().map_err(|e| at("listing formats", e))?.iter().map(|d| d.fourcc.repr).collect();
        let Some(format) = V4l2Format::choose(&offered) else {
            let names: Vec<String> = offered.iter().map(|c| String::from_utf8_lossy(c).trim().to_string()).collect();
            return Err(LiveError::Device(format!(
                "v4l2: {}: offers {}; lumetric reads GREY, Y16, YUYV or MJPG",
                path.display(),
                names.join(", ")
            )));
        };
        let current = device.format().map_err(|e| at("VIDIOC_G_FMT", e))?;
        let want = v4l::Format::new(current.width, current.height, v4l::FourCC::new(&format.fourcc()));
        let got = device.set_format(&want).map_err(|e| at("VIDIOC_S_FMT", e))?;
        if got.fourcc.repr != format.fourcc() {
            return Err(LiveError::Device(format!(
                "v4l2: {}: asked for {}, the driver set {}",
                path.display(),
                String::from_utf8_lossy(&format.fourcc()),
                String::from_utf8_lossy(&got.fourcc.repr)
            )));
        }
        let controls = device.query_controls().unwrap_or_default();
        let exposure = controls.iter().any(|c| c.id == CID_EXPOSURE_ABSOLUTE);
        let mut stream = v4l::io::mmap::Stream::with_buffers(&device, v4l::buffer::Type::VideoCapture, BUFFERS)
            .map_err(|e| at("mmap stream", e))?;
        stream.set_timeout(timeout);
        let name = format!("V4L2 {} ({}, {})", caps.card, path.display(), String::from_utf8_lossy(&format.fourcc()));
        let stride = if got.stride > 0 { got.stride as usize } else { got.width as usize };
        let stream = Some(stream);
        Ok(Self { device, stream, name, format, size: (got.width, got.height), stride, exposure, timeout })
    }

    /// The negotiated format.
    #[must_use]
    pub fn format(&self) -> V4l2Format {
        self.format
    }
}

/// Stops `stream` with `stop`, then drops it; if stopping fails the stream is leaked
/// instead (its buffers stay mapped until the process ends) and the error returned.
/// `v4l`'s `Stream` panics in its own drop when stopping fails (other than ENODEV):
/// stopping it here first keeps a failing driver from aborting the scan's cleanup.
pub fn release_stream<S>(mut stream: S, stop: impl FnOnce(&mut S) -> std::io::Result<()>) -> std::io::Result<()> {
    match stop(&mut stream) {
        Ok(()) => {
            drop(stream);
            Ok(())
        }
        Err(e) => {
            std::mem::forget(stream);
            Err(e)
        }
    }
}

impl Drop for V4l2Camera {
    fn drop(&mut self) {
        if let Some(stream) = self.stream.take() {
            if let Err(e) = release_stream(stream, v4l::io::traits::Stream::stop) {
                eprintln!("warning: {}: stopping the stream failed ({e}); its buffers are left mapped", self.name);
            }
        }
    }
}

impl Camera for V4l2Camera {
    fn size(&self) -> Option<(u32, u32)> {
        Some(self.size)
    }

    fn pixel_format(&self) -> PixelFormat {
        self.format.pixel_format()
    }

    fn exposure_us(&self) -> Option<f64> {
        if !self.exposure {
            return None;
        }
        match self.device.control(CID_EXPOSURE_ABSOLUTE).ok()?.value {
            v4l::control::Value::Integer(v) => Some(v as f64 * 100.0),
            _ => None,
        }
    }

    fn set_exposure_us(&mut self, us: f64) -> Result<(), LiveError> {
        if !self.exposure {
            return Err(LiveError::Unsupported { device: self.name.clone(), what: "exposure_absolute".into() });
        }
        let set = |id, v| self.device.set_control(v4l::Control { id, value: v4l::control::Value::Integer(v) });
        // Auto exposure off first: drivers ignore exposure_absolute while it is on.
        let _ = set(CID_EXPOSURE_AUTO, EXPOSURE_MANUAL);
        let units = (us / 100.0).round().max(1.0) as i64;
        set(CID_EXPOSURE_ABSOLUTE, units)
            .map_err(|e| LiveError::Device(format!("{}: exposure_absolute {units} (×100 µs): {e}", self.name)))
    }

    fn trigger(&self) -> Trigger {
        Trigger::FreeRun
    }

    fn grab(&mut self) -> Result<Grabbed, LiveError> {
        let asked = monotonic_ns();
        let timeout_ms = u64::try_from(self.timeout.as_millis()).unwrap_or(u64::MAX);
        // At most the queued buffers plus one can predate the call.
        for _ in 0..=BUFFERS + 1 {
            let stream =
                self.stream.as_mut().ok_or_else(|| LiveError::Device(format!("{}: stream closed", self.name)))?;
            let (buf, meta) = stream.next().map_err(|e| match e.kind() {
                std::io::ErrorKind::TimedOut => LiveError::Timeout { device: self.name.clone(), timeout_ms },
                _ => LiveError::Device(format!("{}: VIDIOC_DQBUF: {e}", self.name)),
            })?;
            let ts = u64::try_from(meta.timestamp.sec).unwrap_or(0).saturating_mul(1_000_000_000)
                + u64::try_from(meta.timestamp.usec).unwrap_or(0).saturating_mul(1000);
            if ts < asked {
                continue;
            }
            let (w, h) = (self.size.0 as usize, self.size.1 as usize);
            let frame = self.format.frame(buf, meta.bytesused as usize, w, h, self.stride)?;
            return Ok(Grabbed { frame, timestamp_ns: ts });
        }
        Err(LiveError::Device(format!(
            "{}: every frame is stamped before the grab (the driver's timestamps are not the monotonic clock)",
            self.name
        )))
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::release_stream;
    use std::cell::Cell;
    use std::rc::Rc;

    /// A stream that, like v4l's, panics in its drop if it was not stopped.
    struct Strict {
        stopped: bool,
        drops: Rc<Cell<u32>>,
    }

    impl Drop for Strict {
        fn drop(&mut self) {
            self.drops.set(self.drops.get() + 1);
            assert!(self.stopped, "dropped while streaming");
        }
    }

    #[test]
    fn a_stream_that_fails_to_stop_is_leaked_not_dropped() {
        let drops = Rc::new(Cell::new(0));
        let ok = Strict { stopped: false, drops: Rc::clone(&drops) };
        release_stream(ok, |s| {
            s.stopped = true;
            Ok(())
        })
        .unwrap();
        assert_eq!(drops.get(), 1, "a stopped stream is dropped");
        let failing = Strict { stopped: false, drops: Rc::clone(&drops) };
        let e = release_stream(failing, |_| Err(std::io::Error::other("VIDIOC_STREAMOFF: EIO"))).unwrap_err();
        assert!(e.to_string().contains("EIO"), "{e}");
        assert_eq!(drops.get(), 1, "the failing stream was not dropped (its drop would panic)");
    }
}
