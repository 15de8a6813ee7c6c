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

/// Replays camera frames of uniform projector levels captured earlier (e.g.
/// `level_128.png` for a projector showing grey 128 everywhere) as a [`ProCam`],
/// so that response calibration runs the same on recorded frames as on devices.
#[derive(Debug, Clone)]
pub struct UniformLevelReplay {
    projector: (u32, u32),
    frames: std::collections::BTreeMap<u8, Frame>,
}

impl UniformLevelReplay {
    /// Frames keyed by the uniform level shown when each was taken.
    pub fn new(projector: (u32, u32), frames: std::collections::BTreeMap<u8, Frame>) -> Result<Self, HwError> {
        let Some(first) = frames.values().next() else {
            return Err(HwError::Device("no frame to replay".into()));
        };
        let size = first.size();
        if let Some((level, f)) = frames.iter().find(|(_, f)| f.size() != size) {
            let (w, h) = f.size();
            return Err(HwError::Device(format!(
                "the frame of level {level} is {w}x{h}, the others are {}x{}",
                size.0, size.1
            )));
        }
        Ok(Self { projector, frames })
    }

    /// The levels that have a frame.
    #[must_use]
    pub fn levels(&self) -> Vec<u8> {
        self.frames.keys().copied().collect()
    }
}

impl ProCam for UniformLevelReplay {
    fn projector_size(&self) -> (u32, u32) {
        self.projector
    }

    fn camera_size(&self) -> (u32, u32) {
        let (w, h) = self.frames.values().next().map_or((0, 0), Frame::size);
        (w as u32, h as u32)
    }

    fn capture(&mut self, pattern: &Image<u8>) -> Result<Frame, HwError> {
        let level = pattern.as_slice().first().copied().unwrap_or(0);
        if pattern.as_slice().iter().any(|&v| v != level) {
            return Err(HwError::Device(
                "replay holds frames of uniform levels only, the pattern is not uniform".into(),
            ));
        }
        self.frames.get(&level).cloned().ok_or_else(|| HwError::Device(format!("no recorded frame for level {level}")))
    }
}
