//! cargo run --release -p lumetric --example gray_timing
use lumetric::codec::gray::GrayCode;
use lumetric::codec::Codec;
use lumetric::frames::FrameStack;
use lumetric::image::Image;
use std::time::Instant;
fn main() {
    let codec = GrayCode::new(1024, 768).unwrap();
    let kinds = GrayCode::opencv_layout(1024, 768);
    let frames: Vec<Image<u8>> = kinds
        .iter()
        .map(|k| {
            let p = codec.pattern(k);
            Image::from_fn(1280, 1024, |x, y| p[((x * 7 / 10).min(1023), (y * 7 / 10).min(767))] / 2 + 30)
        })
        .collect();
    let fs = FrameStack::U8(frames);
    for _ in 0..3 {
        codec.decode(&fs, &kinds).unwrap();
    }
    let t = Instant::now();
    let n = 20;
    for _ in 0..n {
        std::hint::black_box(codec.decode(&fs, &kinds).unwrap());
    }
    let dt = t.elapsed().as_secs_f64() / n as f64;
    println!("{:.2} ms, {:.1} Mpx/s", dt * 1e3, 1.31072 / dt);
}
