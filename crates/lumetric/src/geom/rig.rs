//! The calibrated camera–projector rig.
