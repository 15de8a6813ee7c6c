// cargo run --release -p lumetric --example estimator_table
//! Validates the random-phase-error estimators by simulation, as the seed's fig. 8
//! but on a 7 σ_I × 9 I_pp grid (63 points, 0.1 ≤ σ_I ≤ 3, 5 ≤ I_pp ≤ 250 grey
//! levels), N = 3, 20 000 trials per point, integer (8-bit) samples, and prints
//! a markdown table for BENCHMARKS.md with the summary line.

use lumetric::metrology::uncertainty::{linspace, summary, validate_estimator};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (steps, trials, seed) = (3, 20_000, 2026);
    let rows = validate_estimator(&linspace(0.1, 3.0, 7), &linspace(5.0, 250.0, 9), steps, trials, seed)?;
    println!("N = {steps}, {trials} trials per point, seed {seed}, samples rounded to integers (A = 128, q = 1).");
    println!();
    println!("| σ_I (DN) | I_pp (DN) | measured σ_φ (rad) | exact (rad) | seed √3 (rad) | exact rel. err. | seed rel. err. |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {:.3} | {:.1} | {:.5} | {:.5} | {:.5} | {:+.1} % | {:+.1} % |",
            r.sigma_i,
            r.i_pp,
            r.measured_sigma_rad,
            r.exact_rad,
            r.seed_rad,
            100.0 * r.rel_error_exact(),
            100.0 * r.rel_error_seed()
        );
    }
    println!();
    println!("{}", summary(&rows).describe());
    let linear: Vec<_> = rows.iter().copied().filter(|r| r.exact_rad < 0.2).collect();
    println!("Where the exact estimator predicts σ_φ < 0.2 rad: {}", summary(&linear).describe());
    Ok(())
}
