//! Gray code.
