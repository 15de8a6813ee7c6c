//! The hardware boundary: a projector and a camera that capture one frame per pattern.
//!
//! The virtual rig in `lumetric-sim` implements [`ProCam`]; a real camera and
//! projector (or a folder of frames being replayed) plug in the same way.

use crate::frames::{Frame, FrameStack, FrameStackError};
use crate::image::Image;

/// An error from a device.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// The pattern does not fit the projector.
    #[error("pattern is {got_w}x{got_h}, the projector is {want_w}x{want_h}")]
    PatternSize {
        /// Pattern width.
        got_w: usize,
        /// Pattern height.
        got_h: usize,
        /// Projector width.
        want_w: u32,
        /// Projector height.
        want_h: u32,
    },
    /// The device failed.
    #[error("device error: {0}")]
    Device(String),
    /// The frames do not form one capture.
    #[error(transparent)]
    Frames(#[from] FrameStackError),
}

/// A projector and a camera triggered together: show a pattern, take a frame.
pub trait ProCam {
    /// Projector `(width, height)` in pixels.
    fn projector_size(&self) -> (u32, u32);
    /// Camera `(width, height)` in pixels.
    fn camera_size(&self) -> (u32, u32);
    /// Shows `pattern` and returns one camera frame of the scene lit by it.
    fn capture(&mut self, pattern: &Image<u8>) -> Result<Frame, HwError>;
}

/// Captures one frame per pattern, in order.
pub fn scan(rig: &mut dyn ProCam, patterns: &[Image<u8>]) -> Result<FrameStack, HwError> {
    let (pw, ph) = rig.projector_size();
    let mut frames = Vec::with_capacity(patterns.len());
    for p in patterns {
        if p.size() != (pw as usize, ph as usize) {
            return Err(HwError::PatternSize { got_w: p.width(), got_h: p.height(), want_w: pw, want_h: ph });
        }
        frames.push(rig.capture(p)?);
    }
    Ok(FrameStack::from_frames(frames, &[])?)
}
