//! Calibration: projector response and linearisation.
