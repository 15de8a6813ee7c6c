//! Gray decoding throughput on a 42-frame 1280×1024 capture held in memory.
//!
//! Run: `cargo bench -p lumetric --bench gray_decode`
//!
//! The frames are the OpenCV-layout patterns of a 1024×768 projector seen by a
//! 1280×1024 camera through an affine map (0.7 projector px per camera px)
//! with a fixed pseudo-random noise of a few grey levels. When the real set
//! `../shared/data/procam-graycode-kamino410/sample_data/capture_0` is present
//! it is benchmarked too.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lumetric::codec::gray::GrayCode;
use lumetric::codec::Codec;
use lumetric::frames::FrameStack;

fn real_capture() -> Option<FrameStack> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/procam-graycode-kamino410/sample_data/capture_0");
    let layout = lumetric::capture::manifest::Layout::OpenCvGrayCode { width: 1024, height: 768 };
    lumetric::capture::load::load_capture(&dir, Some(layout), lumetric::io::ColorPolicy::Strict).ok().map(|c| c.frames)
}

fn bench(c: &mut Criterion) {
    let codec = GrayCode::new(1024, 768).expect("valid size");
    let kinds = GrayCode::opencv_layout(1024, 768);
    let frames = common::camera_view(kinds.iter().map(|k| codec.pattern(k)), 7);
    let mut group = c.benchmark_group("gray_decode");
    group.throughput(Throughput::Elements(1280 * 1024));
    group.bench_function("fresh_output", |b| b.iter(|| codec.decode(&frames, &kinds).expect("decodes")));
    let mut out = codec.decode(&frames, &kinds).expect("decodes");
    group
        .bench_function("reused_output", |b| b.iter(|| codec.decode_into(&frames, &kinds, &mut out).expect("decodes")));
    if let Some(real) = real_capture() {
        group.bench_function("kamino410_capture_0_reused_output", |b| {
            b.iter(|| codec.decode_into(&real, &kinds, &mut out).expect("decodes"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
