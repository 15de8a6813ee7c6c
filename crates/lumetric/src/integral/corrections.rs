//! Fine position corrections (placeholder, filled below).
