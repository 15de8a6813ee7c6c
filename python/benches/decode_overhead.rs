//! The Rust side of the Python overhead figure (python/bench/overhead.py runs both):
//! Gray-decoding the 42 in-memory frames of kamino410 capture_0 into a fresh
//! correspondence through the library path `lumetric.decode(frames, manifest)` takes
//! (`common::decode`: the frames one C-contiguous buffer lent as a `FramesRef`, the codec
//! configured from the manifest, `decode_configured`). Timed in wall time and in process
//! CPU time (every thread: the figure a loaded machine pollutes least), as
//! python/bench/overhead.py times the Python call.
//!
//! Run: `cargo bench --manifest-path python/Cargo.toml --bench decode_overhead`
//! (needs ../shared/data; without it the bench says so and measures nothing).

use criterion::{criterion_group, criterion_main, Criterion};

mod common;
#[path = "../../crates/lumetric/benches/common/timing.rs"]
mod timing;

fn bench(c: &mut Criterion) {
    let Some((cap, codec, planes)) = common::capture() else { return };
    let decode = || common::decode(&cap, &codec, &planes);
    let mut group = c.benchmark_group("python_overhead");
    group.sample_size(30);
    group.bench_function("rust_decode_kamino410_capture_0", |b| b.iter(decode));
    // criterion's "time" here is process CPU time.
    group.bench_function("rust_decode_kamino410_capture_0_cpu", |b| {
        b.iter_custom(|iters| {
            let start = timing::cpu_now();
            for _ in 0..iters {
                criterion::black_box(decode());
            }
            timing::cpu_now() - start
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
