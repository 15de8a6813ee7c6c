//! How much phase noise each temporal unwrapping rule survives.
//!
//! Per pixel: a true position u, the wrapped window phases of every fringe count
//! plus Gaussian noise σ_φ (rad, the same on every count), unwrapped by the rule.
//! For each rule, the largest σ_φ at which ≥ 99.9 % of pixels get the right
//! fringe order (bisection, 100 000 pixels, fixed seed), with and without the
//! residual check at its default threshold (π/2: a pixel counts only if it is
//! also marked valid).
//!
//! `cargo run --release -p lumetric --example unwrap_noise`

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use lumetric::codec::unwrap::{wrap_positive, UnwrapMethod, Unwrapper};
use rand::{Rng, SeedableRng};

const PIXELS: usize = 100_000;

fn gauss(rng: &mut impl Rng) -> f64 {
    let (a, b): (f64, f64) = (rng.gen_range(f64::MIN_POSITIVE..1.0), rng.gen_range(0.0..1.0));
    (-2.0 * a.ln()).sqrt() * (TAU * b).cos()
}

/// Fractions of pixels with the right order, and right and under the residual threshold.
fn score(un: &Unwrapper, sigma: f64) -> (f64, f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let counts = un.counts();
    let top = f64::from(*counts.last().unwrap_or(&1));
    let (mut right, mut right_valid) = (0usize, 0usize);
    let mut psi = vec![0f64; counts.len()];
    for _ in 0..PIXELS {
        let u: f64 = rng.gen_range(0.0..1.0);
        for (p, &t) in psi.iter_mut().zip(counts) {
            *p = wrap_positive(TAU * f64::from(t) * u + sigma * gauss(&mut rng));
        }
        let got = un.unwrap(&psi);
        // The window is circular: a position carried across its two ends by noise
        // is an edge effect (the decoder's out_of_range), not a wrong order.
        let d = (got.phase - TAU * top * u).rem_euclid(TAU * top);
        let ok = got.phase.is_finite() && d.min(TAU * top - d) < PI;
        right += usize::from(ok);
        right_valid += usize::from(ok && got.residual <= FRAC_PI_2);
    }
    (right as f64 / PIXELS as f64, right_valid as f64 / PIXELS as f64)
}

/// The largest σ at which `pick(score) ≥ 0.999`, by bisection on [0, 2].
fn onset(un: &Unwrapper, pick: fn((f64, f64)) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 2.0f64);
    for _ in 0..14 {
        let mid = 0.5 * (lo + hi);
        if pick(score(un, mid)) >= 0.999 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

fn main() {
    let sets: [(UnwrapMethod, &[u32]); 8] = [
        (UnwrapMethod::Ladder, &[1, 2, 4, 8, 16, 32, 64]),
        (UnwrapMethod::Ladder, &[1, 8, 64]),
        (UnwrapMethod::Heterodyne, &[63, 64]),
        (UnwrapMethod::Heterodyne, &[15, 16]),
        (UnwrapMethod::Heterodyne, &[59, 64, 70]),
        (UnwrapMethod::NumberTheoretic, &[59, 64]),
        (UnwrapMethod::NumberTheoretic, &[59, 64, 70]),
        (UnwrapMethod::NumberTheoretic, &[7, 8, 64]),
    ];
    println!("| rule | fringe counts | max σ_φ, ≥ 99.9 % right order (rad) | same, and passing the residual check π/2 (rad) |");
    println!("|---|---|---:|---:|");
    for (m, counts) in sets {
        let Ok(un) = Unwrapper::new(m, counts.to_vec()) else {
            eprintln!("{counts:?}: not a valid {} set", m.name());
            continue;
        };
        let a = onset(&un, |s| s.0);
        let b = onset(&un, |s| s.1);
        let list: Vec<String> = counts.iter().map(u32::to_string).collect();
        println!("| {} | {} | {a:.4} | {b:.4} |", m.name(), list.join(", "));
    }
}
