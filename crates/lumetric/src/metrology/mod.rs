//! Metrology: heights from phase, uncertainty, region measurements.
