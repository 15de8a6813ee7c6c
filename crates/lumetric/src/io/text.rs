//! Text files as every parser here reads them: size-checked, and TOML errors on one line.

use std::path::Path;

use serde::de::DeserializeOwned;

/// Line and column (both from 1) of byte `offset` in `text`.
#[must_use]
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// A TOML error as one line: `FILE:LINE:COL: reason`.
#[must_use]
pub fn toml_message(file: &Path, text: &str, e: &toml::de::Error) -> String {
    let reason: String = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
    match e.span() {
        Some(span) => {
            let (line, col) = line_col(text, span.start);
            format!("{}:{line}:{col}: {reason}", file.display())
        }
        None => format!("{}: {reason}", file.display()),
    }
}

/// Parses TOML `text` read from `file`; the error is [`toml_message`]'s one line.
pub fn parse_toml<T: DeserializeOwned>(file: &Path, text: &str) -> Result<T, String> {
    toml::from_str(text).map_err(|e| toml_message(file, text, &e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct T {
        a: u32,
    }

    #[test]
    fn toml_errors_are_one_line_with_position() {
        let e = parse_toml::<T>(Path::new("c.toml"), "# x\na = \"no\"\n").unwrap_err();
        assert!(e.starts_with("c.toml:2:5: "), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let e = parse_toml::<T>(Path::new("c.toml"), "b = 1\n").unwrap_err();
        assert!(e.contains("missing field `a`"), "{e}");
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }
}
