//! The length unit of a calibrated rig.
//!
//! A rig's lengths (the translation, and so every triangulated point) are in the unit of
//! the calibration board's square side as it was given to the calibration. lumetric's
//! rig files say which (`units = "mm"`, the default when a file does not say); a rig
//! calibrated with the square side set to 1 is in **squares** ("board units"), and may
//! carry the length of one square in mm when it is known (`unit_mm`).
//!
//! ```
//! use lumetric::geom::units::LengthUnit;
//! let u = LengthUnit::parse("cm").unwrap();
//! assert_eq!((u.name(), u.to_mm()), ("cm", Some(10.0)));
//! let sq = LengthUnit::parse_with_mm("square", Some(24.5)).unwrap();
//! assert_eq!((sq.name(), sq.to_mm()), ("square", Some(24.5)));
//! assert_eq!(LengthUnit::parse("board units").unwrap().to_mm(), None);
//! ```

/// A length unit: a metric or imperial unit, or the calibration board's square.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LengthUnit {
    /// Millimetres (the default).
    #[default]
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Micrometres.
    Um,
    /// Inches (25.4 mm).
    In,
    /// The side of one square of the calibration board ("board units"), with its
    /// length in mm when known.
    Square {
        /// One square in mm, when known.
        mm: Option<f64>,
    },
}

/// The spellings [`LengthUnit::parse`] accepts, for messages.
pub const UNIT_NAMES: &str = "mm, cm, m, um, in, square (board units)";

impl LengthUnit {
    /// Parses a unit name: `mm`, `cm`, `m`, `um` (`µm`, `micron`), `in` (`inch`), or
    /// `square` / `squares` / `board` / `board units` (case and surrounding space ignored;
    /// long names such as `millimetres` too). The error is a one-line reason that names the
    /// accepted spellings.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim().to_ascii_lowercase();
        Ok(match t.as_str() {
            "mm" | "millimetre" | "millimetres" | "millimeter" | "millimeters" => Self::Mm,
            "cm" | "centimetre" | "centimetres" | "centimeter" | "centimeters" => Self::Cm,
            "m" | "metre" | "metres" | "meter" | "meters" => Self::M,
            "um" | "µm" | "μm" | "micron" | "microns" | "micrometre" | "micrometres" | "micrometer" | "micrometers" => {
                Self::Um
            }
            "in" | "inch" | "inches" => Self::In,
            "square" | "squares" | "board" | "board unit" | "board units" | "board_units" | "board-units" => {
                Self::Square { mm: None }
            }
            _ => {
                let shown: String = text.chars().take(40).collect();
                return Err(format!("\"{shown}\" is not a length unit, expected one of {UNIT_NAMES}"));
            }
        })
    }

    /// [`LengthUnit::parse`] with the length of one unit in mm (`unit_mm`): required to be
    /// positive and finite; for a board square it is stored, for the other units it must
    /// agree with the unit's own factor (within 1e-9).
    pub fn parse_with_mm(text: &str, unit_mm: Option<f64>) -> Result<Self, String> {
        let unit = Self::parse(text)?;
        let Some(mm) = unit_mm else { return Ok(unit) };
        if !(mm.is_finite() && mm > 0.0) {
            return Err(format!("unit_mm must be a positive number of mm, got {mm}"));
        }
        match unit {
            Self::Square { .. } => Ok(Self::Square { mm: Some(mm) }),
            known => {
                let own = known.to_mm().unwrap_or(1.0);
                if ((mm - own) / own).abs() > 1e-9 {
                    Err(format!(
                        "unit_mm = {mm} contradicts units = \"{}\" (1 {} = {own} mm)",
                        known.name(),
                        known.name()
                    ))
                } else {
                    Ok(known)
                }
            }
        }
    }

    /// The canonical name, as lumetric writes it (`units = "..."`): `mm`, `cm`, `m`, `um`,
    /// `in` or `square`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mm => "mm",
            Self::Cm => "cm",
            Self::M => "m",
            Self::Um => "um",
            Self::In => "in",
            Self::Square { .. } => "square",
        }
    }

    /// The label printed after numbers in pictures and messages: `mm`, `cm`, `m`, `µm`,
    /// `in`, `squares`.
    #[must_use]
    pub fn label(&self) -> &'static str {
        match self {
            Self::Um => "µm",
            Self::Square { .. } => "squares",
            other => other.name(),
        }
    }

    /// The length of one unit in mm; `None` for a board square of unknown size.
    #[must_use]
    pub fn to_mm(&self) -> Option<f64> {
        match self {
            Self::Mm => Some(1.0),
            Self::Cm => Some(10.0),
            Self::M => Some(1000.0),
            Self::Um => Some(1e-3),
            Self::In => Some(25.4),
            Self::Square { mm } => *mm,
        }
    }

    /// The factor to mm that a file stores beside `units`: only for a board square of known size.
    #[must_use]
    pub fn unit_mm(&self) -> Option<f64> {
        match self {
            Self::Square { mm } => *mm,
            _ => None,
        }
    }

    /// A description for messages and file comments: `mm`, or `squares (1 square = 24.5 mm)`,
    /// or `squares (board units, size in mm unknown)`.
    #[must_use]
    pub fn describe(&self) -> String {
        match self {
            Self::Square { mm: Some(mm) } => format!("squares (1 square = {mm} mm)"),
            Self::Square { mm: None } => "squares (board units, size in mm unknown)".to_string(),
            other => other.label().to_string(),
        }
    }
}

impl std::fmt::Display for LengthUnit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_factors() {
        for u in [
            LengthUnit::Mm,
            LengthUnit::Cm,
            LengthUnit::M,
            LengthUnit::Um,
            LengthUnit::In,
            LengthUnit::Square { mm: None },
        ] {
            assert_eq!(LengthUnit::parse(u.name()).unwrap(), u);
        }
        assert_eq!(LengthUnit::parse(" Metres ").unwrap(), LengthUnit::M);
        assert_eq!(LengthUnit::parse("µm").unwrap().to_mm(), Some(1e-3));
        assert_eq!(LengthUnit::In.to_mm(), Some(25.4));
        assert_eq!(LengthUnit::parse("board units").unwrap(), LengthUnit::Square { mm: None });
    }

    #[test]
    fn bad_units_and_factors_are_refused_with_the_spellings() {
        let e = LengthUnit::parse("furlong").unwrap_err();
        assert_eq!(e, "\"furlong\" is not a length unit, expected one of mm, cm, m, um, in, square (board units)");
        let e = LengthUnit::parse_with_mm("square", Some(-2.0)).unwrap_err();
        assert_eq!(e, "unit_mm must be a positive number of mm, got -2");
        assert!(LengthUnit::parse_with_mm("square", Some(f64::NAN)).is_err());
        let e = LengthUnit::parse_with_mm("cm", Some(25.0)).unwrap_err();
        assert_eq!(e, "unit_mm = 25 contradicts units = \"cm\" (1 cm = 10 mm)");
        assert_eq!(LengthUnit::parse_with_mm("cm", Some(10.0)).unwrap(), LengthUnit::Cm);
        assert_eq!(
            LengthUnit::parse_with_mm("squares", Some(24.5)).unwrap().describe(),
            "squares (1 square = 24.5 mm)"
        );
    }
}
