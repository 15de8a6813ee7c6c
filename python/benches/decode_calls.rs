//! `N` calls of the decode `lumetric.decode(frames, manifest)` makes, from Rust, after one
//! warm-up call, for instruction counts (callgrind) and getrusage figures that a loaded
//! machine cannot pollute: `callgrind(N = 2) − callgrind(N = 0)` is two calls' user-space
//! instructions, to compare with `python python/bench/overhead.py --calls N` under the
//! same tool. Prints the calls' CPU seconds, system seconds and page faults per call.
//!
//! Run: `cargo bench --manifest-path python/Cargo.toml --bench decode_calls -- N`
//! (needs ../shared/data).

mod common;

/// (CPU s, system s, minor page faults) of this process so far.
fn usage() -> (f64, f64, i64) {
    // SAFETY: getrusage only writes into the zeroed struct it is given.
    #[allow(unsafe_code)]
    let r = unsafe {
        let mut r: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut r);
        r
    };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(r.ru_utime) + s(r.ru_stime), s(r.ru_stime), r.ru_minflt)
}

fn main() {
    // `cargo bench` passes `--bench`; the count is the first number.
    let n: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(10);
    let Some((cap, codec, planes)) = common::capture() else { return };
    drop(std::hint::black_box(common::decode(&cap, &codec, &planes)));
    let (c0, s0, f0) = usage();
    for _ in 0..n {
        drop(std::hint::black_box(common::decode(&cap, &codec, &planes)));
    }
    let (c1, s1, f1) = usage();
    let per = |v: f64| v / n.max(1) as f64;
    println!(
        "{{\"calls\": {n}, \"cpu_s_per_call\": {}, \"sys_s_per_call\": {}, \"page_faults_per_call\": {}}}",
        per(c1 - c0),
        per(s1 - s0),
        per((f1 - f0) as f64)
    );
}
