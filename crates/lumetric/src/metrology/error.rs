//! The error of the metrology area.

/// An error in metrology input: sizes, counts, parameters or regions that do not fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetrologyError {
    /// An image does not have the size of the image it must match.
    #[error("{what} is {got_w}x{got_h}, {like} is {want_w}x{want_h}")]
    Size {
        /// The image that does not fit, e.g. "reference phase".
        what: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The image it must match, e.g. "the object phase".
        like: String,
        /// Width expected.
        want_w: usize,
        /// Height expected.
        want_h: usize,
    },
    /// A list has the wrong number of entries.
    #[error("{what}: got {got}, expected {want}")]
    Count {
        /// What was counted, e.g. "frames".
        what: String,
        /// How many were given.
        got: usize,
        /// What was expected, e.g. "at least 2".
        want: String,
    },
    /// A parameter is out of its range.
    #[error("{name} is {value}, expected {expected}")]
    Parameter {
        /// The parameter's name, e.g. "tolerance_mm".
        name: String,
        /// The value given.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A measurement region reaches outside the image.
    #[error("region {region} reaches outside the {width}x{height} height map")]
    RegionOutside {
        /// The region, as written by its `Display`.
        region: String,
        /// Map width.
        width: usize,
        /// Map height.
        height: usize,
    },
    /// A measurement region holds no pixel with a finite height.
    #[error("region {region} holds no pixel with a valid height ({pixels} pixels, all NaN or none)")]
    EmptyRegion {
        /// The region, as written by its `Display`.
        region: String,
        /// Pixels the region covers.
        pixels: usize,
    },
    /// A result with no valid pixel, and why (e.g. "the object phase is valid at none of 307200 pixels").
    #[error("no pixel has a valid {what}: {why}")]
    NoValidPixel {
        /// What was computed, e.g. "height".
        what: String,
        /// Why every pixel is invalid.
        why: String,
    },
    /// A sensitivity file that is not what `lumetric calibrate sensitivity` writes.
    #[error("not a sensitivity file of `lumetric calibrate sensitivity`: {why}")]
    NotSensitivity {
        /// What is wrong.
        why: String,
    },
    /// A number over the limits policy.
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}

impl MetrologyError {
    /// A [`MetrologyError::Parameter`] from displayable parts.
    pub(crate) fn param(name: &str, value: impl std::fmt::Display, expected: &str) -> Self {
        Self::Parameter { name: name.to_owned(), value: value.to_string(), expected: expected.to_owned() }
    }

    /// A [`MetrologyError::Size`] for `what` (`got`) against `like` (`want`).
    pub(crate) fn size(
        what: impl Into<String>,
        got: (usize, usize),
        like: impl Into<String>,
        want: (usize, usize),
    ) -> Self {
        Self::Size { what: what.into(), got_w: got.0, got_h: got.1, like: like.into(), want_w: want.0, want_h: want.1 }
    }
}
