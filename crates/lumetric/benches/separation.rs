//! Direct/global separation and the robust Gray classification, Mpx/s on a
//! 1280×1024 capture held in memory.
//!
//! Run: `cargo bench -p lumetric --bench separation`
//!
//! Frames: 8 shifted stripes (period 8 px) and the 42-frame OpenCV-layout Gray
//! code of a 1024×768 projector seen through an affine map (0.7 projector px per
//! camera px) with a little fixed pseudo-random noise.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lumetric::codec::classify::{decode_classified, RobustRules};
use lumetric::codec::gray::GrayCode;
use lumetric::codec::{render_pattern, Codec, FrameKind};
use lumetric::photometry::separation::{separate, SeparationOptions, SeparationShape};

fn bench(c: &mut Criterion) {
    let codec = GrayCode::new(1024, 768).expect("codec");
    let mut kinds = GrayCode::opencv_layout(1024, 768);
    let gray_len = kinds.len();
    kinds.extend((0..8).map(|shift| FrameKind::Separation {
        shape: SeparationShape::Stripes,
        period_px: 8,
        shift,
        shifts: 8,
    }));
    let frames = common::camera_view(kinds.iter().map(|k| render_pattern(k, 1024, 768)), 5);
    let sep: Vec<usize> = (gray_len..kinds.len()).collect();
    let black = kinds.iter().position(|k| *k == FrameKind::Black);
    let mut g = c.benchmark_group("separation_1280x1024");
    g.throughput(Throughput::Elements(1280 * 1024));
    g.sample_size(10);
    g.bench_function("stripes_8_shifts", |b| {
        b.iter(|| separate(&frames, &sep, black, &SeparationOptions::default()).expect("separates"))
    });
    let rules = RobustRules::default();
    g.bench_function("classified_gray_decode", |b| {
        b.iter(|| decode_classified(&codec, &frames, &kinds, &rules).expect("decodes"))
    });
    g.bench_function("plain_gray_decode", |b| b.iter(|| codec.decode(&frames, &kinds).expect("decodes")));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
