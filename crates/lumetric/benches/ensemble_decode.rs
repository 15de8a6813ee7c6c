//! Ensemble decoding throughput (Gray, max-min-SW Gray, XOR-02, XOR-04 on one
//! 1280×1024 capture of a 1024×768 projector, columns and rows: 82 frames), and
//! each bit-plane code alone (42 frames).
//!
//! Run: `cargo bench -p lumetric --bench ensemble_decode`
//!
//! The frames are the patterns seen by a 1280×1024 camera through an affine map
//! (0.7 projector px per camera px) with a fixed pseudo-random noise of a few
//! grey levels, as in the `gray_decode` bench.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lumetric::codec::bitplane::BitPlaneCode;
use lumetric::codec::ensemble::{EnsembleCode, MEMBER_NAMES};
use lumetric::codec::Codec;

fn bench(c: &mut Criterion) {
    let ensemble = EnsembleCode::new(1024, 768, &MEMBER_NAMES, 1).expect("valid");
    let frames = common::camera_view(ensemble.frames().iter().map(|k| ensemble.pattern(k)), 7);
    let kinds = ensemble.frames();
    let mut group = c.benchmark_group("ensemble_decode");
    group.throughput(Throughput::Elements(1280 * 1024));
    group.sample_size(10);
    group.bench_function("ensemble_4_codes", |b| b.iter(|| ensemble.decode(&frames, &kinds).expect("decodes")));
    for codec in [
        BitPlaneCode::xor02(1024, 768).expect("valid"),
        BitPlaneCode::xor04(1024, 768).expect("valid"),
        BitPlaneCode::maxmin_gray(1024, 768).expect("valid"),
    ] {
        let f = common::camera_view(codec.frames().iter().map(|k| codec.pattern(k)), 7);
        let k = codec.frames();
        group.bench_function(codec.name(), |b| b.iter(|| codec.decode(&f, &k).expect("decodes")));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
