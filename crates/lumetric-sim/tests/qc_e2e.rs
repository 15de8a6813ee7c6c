//! The seed-000 inspection on the virtual QC rig: a 315 µm step on a ceramic
//! part, scanned 100 times, measured with a confidence interval.

use lumetric_sim::qc::{run_step_inspection, InspectionConfig};

#[test]
fn step_height_series_matches_its_predicted_uncertainty() {
    let run = run_step_inspection(&InspectionConfig::default()).expect("inspection");
    let r = &run.report;
    eprintln!("{}", serde_json::to_string_pretty(r).expect("json"));
    // The calibrated sensitivity is the rig's design value (385.5 µm/rad).
    assert!(
        (r.sensitivity_um_per_rad - r.design_sensitivity_um_per_rad).abs() < 0.01 * r.design_sensitivity_um_per_rad
    );
    // ≥ 99 % of the scans within ±3σ̂ of the truth.
    assert!(r.within_3sigma_fraction >= 0.99, "within 3σ: {}", r.within_3sigma_fraction);
    // Experimental 3σ within 10 % of the predicted 3σ.
    let ratio = r.experimental_3sigma_um / r.predicted_3sigma_um;
    assert!(
        (0.9..=1.1).contains(&ratio),
        "experimental {} vs predicted {} µm",
        r.experimental_3sigma_um,
        r.predicted_3sigma_um
    );
    assert_eq!(r.unwrap_error_fraction, 0.0);
    assert!(r.valid_fraction > 0.99, "valid {}", r.valid_fraction);
    // Some region size brings 3σ under 1 µm, and the prediction agrees there too.
    let side = r.side_for_1um_px.expect("a region size reaches 1 µm");
    let row = r.regions.iter().find(|x| x.side_px == side).expect("row");
    let rr = row.experimental_3sigma_um / row.predicted_3sigma_um;
    assert!(
        (0.75..=1.25).contains(&rr),
        "at {side} px: experimental {} vs predicted {}",
        row.experimental_3sigma_um,
        row.predicted_3sigma_um
    );
}
