//! Frames shared by the decoding benchmarks: 1024×768 projector patterns seen
//! by a 1280×1024 camera (scale 0.7, offset 60, 25), `20 + 0.8·pattern` plus
//! xorshift noise of `noise_levels` grey levels.

use lumetric::frames::FrameStack;
use lumetric::image::Image;

/// The camera's view of each of `patterns` (1024×768 each).
pub fn camera_view(patterns: impl Iterator<Item = Image<u8>>, noise_levels: u64) -> FrameStack {
    let (w, h) = (1280usize, 1024usize);
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let frames = patterns
        .map(|pat| {
            Image::from_fn(w, h, |x, y| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let px = ((x as f64 * 0.7 + 60.0) as usize).min(1023);
                let py = ((y as f64 * 0.7 + 25.0) as usize).min(767);
                let v = 20.0 + 0.8 * f64::from(pat[(px, py)]) + (state % noise_levels) as f64;
                v.min(255.0) as u8
            })
        })
        .collect();
    FrameStack::U8(frames)
}
