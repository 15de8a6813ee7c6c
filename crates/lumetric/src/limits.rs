//! One limits policy for every number a user (or a file) can hand lumetric.
//!
//! Each user number that sizes an allocation or a loop — pixels of a frame,
//! bytes of a capture, views, planes, phase steps, kernel taps, search spans,
//! the size and nesting of text files — is checked against its bound here
//! before anything is allocated, with checked arithmetic. The defaults fit a
//! 24 GB, 2-core machine with room to spare; each is raised (or lowered) by
//!
//! - an environment variable `LUMETRIC_LIMIT_<NAME>` (e.g.
//!   `LUMETRIC_LIMIT_FRAME_PIXELS=400000000`), read once per process, or
//! - the CLI's `--limit NAME=VALUE` (e.g. `--limit views=100000`), which calls
//!   [`set`] before any work.
//!
//! Exceeding a limit is a [`LimitError`]: one line naming the flag or file, the
//! value, the bound and how to raise it.
//!
//! ```
//! use lumetric::limits::{self, Limit};
//! assert!(limits::check("--stack", 64, Limit::Planes).is_ok());
//! let e = limits::check("--stack", u64::MAX, Limit::Planes).unwrap_err();
//! assert!(e.to_string().contains("--limit planes="), "{e}");
//! ```

use std::sync::RwLock;

/// One bounded quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Limit {
    /// Pixels of one image (camera frame, projector pattern, map).
    FramePixels,
    /// Bytes of all frames of one capture, as decoded in memory.
    CaptureBytes,
    /// Elemental views of one integral set, or calibration views.
    Views,
    /// Planes of a focal stack, or ranges of one sweep.
    Planes,
    /// Phase steps per fringe count, or levels of a response sweep.
    Steps,
    /// Taps of one filter kernel.
    KernelTaps,
    /// Span of a search, in pixels (shifts, disparities).
    SearchPx,
    /// Bytes of one text file (TOML, YAML, XML, JSON, CSV, LUT).
    TextBytes,
    /// Nesting depth of a structured text file (XML elements, YAML blocks).
    Nesting,
}

impl Limit {
    /// Every limit, in the order of the README's table.
    pub const ALL: [Limit; 9] = [
        Limit::FramePixels,
        Limit::CaptureBytes,
        Limit::Views,
        Limit::Planes,
        Limit::Steps,
        Limit::KernelTaps,
        Limit::SearchPx,
        Limit::TextBytes,
        Limit::Nesting,
    ];

    /// The name used by `--limit NAME=VALUE` (and, upper-cased, `LUMETRIC_LIMIT_NAME`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Limit::FramePixels => "frame_pixels",
            Limit::CaptureBytes => "capture_bytes",
            Limit::Views => "views",
            Limit::Planes => "planes",
            Limit::Steps => "steps",
            Limit::KernelTaps => "kernel_taps",
            Limit::SearchPx => "search_px",
            Limit::TextBytes => "text_bytes",
            Limit::Nesting => "nesting",
        }
    }

    /// The unit the value is counted in, for messages.
    #[must_use]
    pub fn unit(self) -> &'static str {
        match self {
            Limit::FramePixels => "pixels",
            Limit::CaptureBytes | Limit::TextBytes => "bytes",
            Limit::Views => "views",
            Limit::Planes => "planes",
            Limit::Steps => "steps",
            Limit::KernelTaps => "taps",
            Limit::SearchPx => "px",
            Limit::Nesting => "levels",
        }
    }

    /// The default bound: what a 24 GB, 2-core machine handles comfortably.
    #[must_use]
    pub fn default_max(self) -> u64 {
        match self {
            // 16384 x 10000: beyond any machine-vision sensor sold today (150 Mpx medium format fits).
            Limit::FramePixels => 164_000_000,
            // 4 GiB of decoded frames (60 frames of 16-bit 34 Mpx): a decode then peaks
            // near 4 GiB plus ~31 bytes per camera pixel, well inside 24 GB.
            Limit::CaptureBytes => 4 << 30,
            Limit::Views => 10_000,
            Limit::Planes => 4_096,
            Limit::Steps => 1_024,
            Limit::KernelTaps => 4_097,
            Limit::SearchPx => 1_000_000,
            // 64 MiB of text: far more than any manifest, calibration or LUT file.
            Limit::TextBytes => 64 << 20,
            Limit::Nesting => 64,
        }
    }

    /// The environment variable that sets this limit for a process.
    #[must_use]
    pub fn env_var(self) -> String {
        format!("LUMETRIC_LIMIT_{}", self.name().to_ascii_uppercase())
    }

    /// The limit of the name `--limit` takes.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Limit> {
        Limit::ALL.into_iter().find(|l| l.name() == name)
    }
}

/// The bounds in force, one per [`Limit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    max: [u64; 9],
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max: Limit::ALL.map(Limit::default_max) }
    }
}

impl Limits {
    /// The defaults, overridden by any `LUMETRIC_LIMIT_<NAME>` environment variable.
    ///
    /// A variable that is not a positive whole number is an error naming it.
    pub fn from_env() -> Result<Self, LimitError> {
        let mut l = Limits::default();
        for lim in Limit::ALL {
            let var = lim.env_var();
            if let Ok(text) = std::env::var(&var) {
                l.set(lim, parse_bound(&text).ok_or(LimitError::BadSetting { what: var, text })?);
            }
        }
        Ok(l)
    }

    /// The bound for `limit`.
    #[must_use]
    pub fn max(&self, limit: Limit) -> u64 {
        self.max[limit as usize]
    }

    /// Sets the bound for `limit`.
    pub fn set(&mut self, limit: Limit, max: u64) {
        self.max[limit as usize] = max;
    }

    /// Applies one `NAME=VALUE` setting, as `--limit` takes it.
    pub fn apply(&mut self, setting: &str) -> Result<(), LimitError> {
        let bad = || LimitError::BadSetting { what: "--limit".into(), text: setting.to_string() };
        let (name, value) = setting.split_once('=').ok_or_else(bad)?;
        let lim = Limit::from_name(name.trim()).ok_or_else(bad)?;
        self.set(lim, parse_bound(value).ok_or_else(bad)?);
        Ok(())
    }

    /// Checks `value` against the bound for `limit`; `what` names the flag or file in the user's spelling.
    pub fn check(&self, what: &str, value: u64, limit: Limit) -> Result<(), LimitError> {
        let max = self.max(limit);
        if value > max {
            return Err(LimitError::Exceeded { what: what.to_string(), value: Some(value), limit, max });
        }
        Ok(())
    }
}

/// A positive whole number; `1e9`, `2_000` and `1,000` forms are accepted.
fn parse_bound(text: &str) -> Option<u64> {
    let t: String = text.trim().chars().filter(|c| *c != '_' && *c != ',').collect();
    let v = t.parse::<u64>().ok().or_else(|| {
        let f = t.parse::<f64>().ok()?;
        (f.is_finite() && f >= 1.0 && f <= u64::MAX as f64 && f.fract() == 0.0).then_some(f as u64)
    })?;
    (v > 0).then_some(v)
}

/// Why a number was refused by the limits policy.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// A value over its bound.
    #[error("{}", exceeded_message(what, *value, *limit, *max))]
    Exceeded {
        /// The flag or file (and field) in the user's spelling.
        what: String,
        /// The value asked for; `None` when it overflowed 64 bits.
        value: Option<u64>,
        /// Which bound.
        limit: Limit,
        /// The bound in force.
        max: u64,
    },
    /// A `--limit` or `LUMETRIC_LIMIT_*` setting that is not `NAME=POSITIVE_INTEGER`.
    #[error("{what}: \"{text}\" is not a limit setting; expected NAME=POSITIVE_INTEGER with NAME one of {}", names())]
    BadSetting {
        /// The flag or variable.
        what: String,
        /// What was given.
        text: String,
    },
}

fn names() -> String {
    Limit::ALL.map(Limit::name).join(", ")
}

fn exceeded_message(what: &str, value: Option<u64>, limit: Limit, max: u64) -> String {
    let value = value.map_or_else(|| "more than 2^64".to_string(), |v| v.to_string());
    format!(
        "{what}: {value} {unit} is over the limit of {max} {unit}; raise it with --limit {name}=N or {env}=N",
        unit = limit.unit(),
        name = limit.name(),
        env = limit.env_var()
    )
}

static CURRENT: RwLock<Option<Limits>> = RwLock::new(None);

/// The limits in force: those given to [`set`], else the defaults with the environment's overrides.
///
/// A malformed `LUMETRIC_LIMIT_*` variable is ignored here (the CLI reports it
/// through [`Limits::from_env`] at start-up).
#[must_use]
pub fn get() -> Limits {
    if let Some(l) = *CURRENT.read().unwrap_or_else(std::sync::PoisonError::into_inner) {
        return l;
    }
    let l = Limits::from_env().unwrap_or_default();
    *CURRENT.write().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(l);
    l
}

/// Puts `limits` in force for the whole process.
pub fn set(limits: Limits) {
    *CURRENT.write().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(limits);
}

/// Checks `value` against the limit in force; `what` names the flag or file.
pub fn check(what: &str, value: u64, limit: Limit) -> Result<(), LimitError> {
    get().check(what, value, limit)
}

/// Checks a count given as `usize`.
pub fn check_count(what: &str, value: usize, limit: Limit) -> Result<(), LimitError> {
    check(what, u64::try_from(value).unwrap_or(u64::MAX), limit)
}

/// Checks `width × height` pixels (overflow-safe) against [`Limit::FramePixels`].
pub fn check_pixels(what: &str, width: u64, height: u64) -> Result<(), LimitError> {
    match width.checked_mul(height) {
        Some(p) => check(what, p, Limit::FramePixels),
        None => Err(LimitError::Exceeded {
            what: what.to_string(),
            value: None,
            limit: Limit::FramePixels,
            max: get().max(Limit::FramePixels),
        }),
    }
}

/// Checks a product of counts (e.g. `frames × pixels × bytes per sample`), overflow-safe.
pub fn check_product(what: &str, factors: &[u64], limit: Limit) -> Result<u64, LimitError> {
    let max = get().max(limit);
    let over = |value| LimitError::Exceeded { what: what.to_string(), value, limit, max };
    let mut p: u64 = 1;
    for &f in factors {
        p = p.checked_mul(f).ok_or_else(|| over(None))?;
    }
    if p > max {
        return Err(over(Some(p)));
    }
    Ok(p)
}

/// Checks a span given as a float (e.g. `--search-px`): it must be finite and within the bound.
pub fn check_span(what: &str, value: f64, limit: Limit) -> Result<(), LimitError> {
    let max = get().max(limit);
    if value.is_nan() || value.abs() > max as f64 {
        let value = (value.is_finite() && value.abs() < u64::MAX as f64).then(|| value.abs().ceil() as u64);
        return Err(LimitError::Exceeded { what: what.to_string(), value, limit, max });
    }
    Ok(())
}

/// Reads a text file after checking its size against [`Limit::TextBytes`].
///
/// Errors name the file: unreadable, too large, or not UTF-8.
pub fn read_text(path: &std::path::Path) -> Result<String, TextFileError> {
    use std::io::Read;
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| TextFileError::Read(name.clone(), e.to_string()))?;
    let max = get().max(Limit::TextBytes);
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    check(&name, len, Limit::TextBytes)?;
    let mut bytes = Vec::new();
    // Read at most one byte past the bound: a file that grows while read is still refused.
    file.take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| TextFileError::Read(name.clone(), e.to_string()))?;
    check(&name, bytes.len() as u64, Limit::TextBytes)?;
    String::from_utf8(bytes).map_err(|e| TextFileError::NotUtf8(name, e.utf8_error().valid_up_to()))
}

/// Why [`read_text`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TextFileError {
    /// The OS refused to open or read the file.
    #[error("{0}: cannot read: {1}")]
    Read(String, String),
    /// The file is larger than the text limit.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// The file is not UTF-8 text.
    #[error("{0}: not UTF-8 text (invalid byte at offset {1})")]
    NotUtf8(String, usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_parse_in_the_forms_people_type() {
        assert_eq!(parse_bound("1000"), Some(1000));
        assert_eq!(parse_bound("1e9"), Some(1_000_000_000));
        assert_eq!(parse_bound("2_000"), Some(2000));
        assert_eq!(parse_bound("0"), None);
        assert_eq!(parse_bound("-5"), None);
        assert_eq!(parse_bound("nan"), None);
        assert_eq!(parse_bound("1.5"), None);
        assert_eq!(parse_bound("1e300"), None);
    }

    #[test]
    fn apply_sets_one_limit_and_refuses_unknown_names() {
        let mut l = Limits::default();
        l.apply("views=5").unwrap();
        assert_eq!(l.max(Limit::Views), 5);
        assert_eq!(l.max(Limit::Planes), Limit::Planes.default_max());
        let e = l.apply("pixels=5").unwrap_err().to_string();
        assert!(e.contains("--limit") && e.contains("frame_pixels"), "{e}");
        assert!(l.apply("views").is_err());
        assert!(l.apply("views=-1").is_err());
    }

    #[test]
    fn exceeded_names_what_value_bound_and_how_to_raise() {
        let mut l = Limits::default();
        l.set(Limit::Views, 10);
        let e = l.check("set.toml [grid]", 11, Limit::Views).unwrap_err().to_string();
        assert_eq!(
            e,
            "set.toml [grid]: 11 views is over the limit of 10 views; raise it with --limit views=N or LUMETRIC_LIMIT_VIEWS=N"
        );
        assert!(l.check("x", 10, Limit::Views).is_ok());
    }

    #[test]
    fn products_and_pixels_never_wrap() {
        assert!(check_pixels("p", u64::MAX, 2).unwrap_err().to_string().contains("more than 2^64"));
        assert!(check_product("c", &[u64::MAX, 3], Limit::CaptureBytes).is_err());
        assert_eq!(check_product("c", &[2, 3, 4], Limit::CaptureBytes).unwrap(), 24);
        assert!(check_span("--search-px", 1e300, Limit::SearchPx).is_err());
        assert!(check_span("--search-px", f64::NAN, Limit::SearchPx).is_err());
        assert!(check_span("--search-px", -20.0, Limit::SearchPx).is_ok());
    }

    #[test]
    fn read_text_refuses_large_and_non_utf8_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.toml");
        std::fs::write(&p, b"x = 1\n").unwrap();
        assert_eq!(read_text(&p).unwrap(), "x = 1\n");
        std::fs::write(&p, [0xff, 0xfe, 0x00]).unwrap();
        assert!(read_text(&p).unwrap_err().to_string().contains("not UTF-8"));
        let e = read_text(&dir.path().join("none.toml")).unwrap_err().to_string();
        assert!(e.contains("none.toml: cannot read"), "{e}");
    }
}
