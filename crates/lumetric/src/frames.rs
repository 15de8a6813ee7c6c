//! Camera frames of one capture: 8- or 16-bit samples, all of one size.

use crate::image::Image;

/// One camera frame, 8 or 16 bits per sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// 8-bit samples.
    U8(Image<u8>),
    /// 16-bit samples (a 10-, 12- or 16-bit camera).
    U16(Image<u16>),
}

impl Frame {
    /// `(width, height)`.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        match self {
            Frame::U8(i) => i.size(),
            Frame::U16(i) => i.size(),
        }
    }

    /// Bits per sample of the container (8 or 16).
    #[must_use]
    pub fn bit_depth(&self) -> u32 {
        match self {
            Frame::U8(_) => 8,
            Frame::U16(_) => 16,
        }
    }

    /// The frame as `f32` grey levels.
    #[must_use]
    pub fn to_f32(&self) -> Image<f32> {
        match self {
            Frame::U8(i) => i.map(|&v| f32::from(v)),
            Frame::U16(i) => i.map(|&v| f32::from(v)),
        }
    }
}

/// Why frames cannot form one capture.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameStackError {
    /// No frame at all.
    #[error("the capture holds no frame")]
    Empty,
    /// A frame differs in size from the first.
    #[error("{name} is {got_w}x{got_h}, the capture is {want_w}x{want_h}")]
    Size {
        /// Name of the offending frame (file name or index).
        name: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// Width of the first frame.
        want_w: usize,
        /// Height of the first frame.
        want_h: usize,
    },
    /// A frame differs in bit depth from the first.
    #[error("{name} has {got} bits per sample, the capture has {want}")]
    Depth {
        /// Name of the offending frame.
        name: String,
        /// Its bit depth.
        got: u32,
        /// Bit depth of the first frame.
        want: u32,
    },
}

/// The frames of one capture, all of one size and one bit depth.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameStack {
    /// 8-bit frames.
    U8(Vec<Image<u8>>),
    /// 16-bit frames.
    U16(Vec<Image<u16>>),
}

impl FrameStack {
    /// Checks that the frames agree in size and depth; `names[i]` names frame `i` in errors
    /// (pass an empty slice to use indices).
    pub fn from_frames(frames: Vec<Frame>, names: &[String]) -> Result<Self, FrameStackError> {
        let first = frames.first().ok_or(FrameStackError::Empty)?;
        let (want_w, want_h) = first.size();
        let want = first.bit_depth();
        let name = |i: usize| names.get(i).cloned().unwrap_or_else(|| format!("frame {i}"));
        for (i, f) in frames.iter().enumerate() {
            let (got_w, got_h) = f.size();
            if (got_w, got_h) != (want_w, want_h) {
                return Err(FrameStackError::Size { name: name(i), got_w, got_h, want_w, want_h });
            }
            if f.bit_depth() != want {
                return Err(FrameStackError::Depth { name: name(i), got: f.bit_depth(), want });
            }
        }
        Ok(if want == 8 {
            FrameStack::U8(
                frames.into_iter().filter_map(|f| if let Frame::U8(i) = f { Some(i) } else { None }).collect(),
            )
        } else {
            FrameStack::U16(
                frames.into_iter().filter_map(|f| if let Frame::U16(i) = f { Some(i) } else { None }).collect(),
            )
        })
    }

    /// Number of frames.
    #[must_use]
    pub fn len(&self) -> usize {
        match self {
            FrameStack::U8(v) => v.len(),
            FrameStack::U16(v) => v.len(),
        }
    }

    /// True when there is no frame.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(width, height)` of every frame, `(0, 0)` when empty.
    #[must_use]
    pub fn size(&self) -> (usize, usize) {
        match self {
            FrameStack::U8(v) => v.first().map_or((0, 0), Image::size),
            FrameStack::U16(v) => v.first().map_or((0, 0), Image::size),
        }
    }

    /// Frame `i` as `f32` grey levels.
    #[must_use]
    pub fn frame_f32(&self, i: usize) -> Option<Image<f32>> {
        match self {
            FrameStack::U8(v) => v.get(i).map(|f| f.map(|&x| f32::from(x))),
            FrameStack::U16(v) => v.get(i).map(|f| f.map(|&x| f32::from(x))),
        }
    }

    /// The largest value a sample can hold (255 or 65535).
    #[must_use]
    pub fn max_value(&self) -> u32 {
        match self {
            FrameStack::U8(_) => 255,
            FrameStack::U16(_) => 65535,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixed_sizes_and_depths_name_the_frame() {
        let a = Frame::U8(Image::new(4, 3, 0));
        let b = Frame::U8(Image::new(4, 2, 0));
        let c = Frame::U16(Image::new(4, 3, 0));
        let names = vec!["a.png".to_string(), "b.png".to_string()];
        let e = FrameStack::from_frames(vec![a.clone(), b], &names).unwrap_err();
        assert_eq!(e.to_string(), "b.png is 4x2, the capture is 4x3");
        let e = FrameStack::from_frames(vec![a.clone(), c], &[]).unwrap_err();
        assert_eq!(e.to_string(), "frame 1 has 16 bits per sample, the capture has 8");
        assert_eq!(FrameStack::from_frames(vec![a.clone(), a], &[]).unwrap().len(), 2);
        assert_eq!(FrameStack::from_frames(vec![], &[]).unwrap_err(), FrameStackError::Empty);
    }
}
