//! Phase decoding + temporal unwrapping throughput: 3 steps × 7 fringe counts
//! (1, 2, 4, …, 64) at 1280×1024 and 2048×1536, frames held in memory.
//!
//! Run: `cargo bench -p lumetric --bench phase_decode`
//!
//! The frames are the projector patterns seen through an affine map at 80 % of
//! the range plus an offset, with a fixed pseudo-random noise of a few grey levels.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lumetric::codec::phase::{exponential_ladder, PhaseCode};
use lumetric::codec::{Axis, Codec};
use lumetric::frames::FrameStack;
use lumetric::image::Image;

fn capture(codec: &PhaseCode, w: usize, h: usize) -> FrameStack {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let (pw, ph) = codec.projector_size();
    let frames = codec
        .patterns()
        .iter()
        .map(|pat| {
            Image::from_fn(w, h, |x, y| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let px = (x * pw as usize / w).min(pw as usize - 1);
                let py = (y * ph as usize / h).min(ph as usize - 1);
                (20.0 + 0.8 * f64::from(pat[(px, py)]) + (state % 5) as f64).min(254.0) as u8
            })
        })
        .collect();
    FrameStack::U8(frames)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("phase_decode");
    group.sample_size(20);
    for (w, h) in [(1280usize, 1024usize), (2048, 1536)] {
        let codec = PhaseCode::new(1024, 768, Axis::X, 3, exponential_ladder(64).expect("ladder")).expect("codec");
        let kinds = codec.frames();
        let frames = capture(&codec, w, h);
        group.throughput(Throughput::Elements((w * h) as u64));
        group.bench_function(format!("3x7_{w}x{h}_fresh_output"), |b| {
            b.iter(|| codec.decode_phase(&frames, &kinds).expect("decodes"))
        });
        let mut out = codec.decode_phase(&frames, &kinds).expect("decodes");
        group.bench_function(format!("3x7_{w}x{h}_reused_output"), |b| {
            b.iter(|| codec.decode_phase_into(&frames, &kinds, &mut out).expect("decodes"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
