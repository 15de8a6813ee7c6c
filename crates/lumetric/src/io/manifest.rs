//! The capture manifest.
