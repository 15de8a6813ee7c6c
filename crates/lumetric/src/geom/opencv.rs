//! OpenCV `cv::FileStorage` files (YAML and XML), as `cv2.FileStorage` writes them.
//!
//! A small hand parser: `serde_yaml` (and YAML 1.2 parsers in general) reject the
//! `%YAML:1.0` directive OpenCV writes (the colon is not YAML syntax) and know nothing of
//! the `!!opencv-matrix` tags, so the subset OpenCV emits is read here directly:
//!
//! - a header (`%YAML:1.0` and `---`, or `<?xml ...?>` and `<opencv_storage>`);
//! - top-level `name: value` entries where a value is a number, a string, a flow
//!   sequence `[ 1, 2 ]`, or a block mapping; `!!opencv-matrix` mappings with
//!   `rows`, `cols`, `dt` and `data: [ ... ]` (data may span lines) become
//!   [`FsMatrix`];
//! - in XML, `<name type_id="opencv-matrix">` elements with `<rows>`, `<cols>`, `<dt>`
//!   and whitespace-separated `<data>`, and plain elements holding scalars or
//!   whitespace-separated sequences.
//!
//! Block sequences (`- item`) and flow mappings (`{ a: 1 }`) are not supported and are
//! reported as parse errors with their line.
//!
//! Both readers are iterative and run in time linear in the file: mappings nest at most
//! [`Limit::Nesting`] levels (a deeper file is refused with its line), duplicate keys are
//! found through a hash set, and line numbers come from a table of line starts. Files are
//! read through [`limits::read_text`] (size-checked). Errors are one line,
//! `FILE:LINE: reason`.

use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

use super::rig::RigError;
use crate::limits::{self, Limit};

/// A dense matrix entry (`!!opencv-matrix`), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct FsMatrix {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// OpenCV element type code (`d` = f64, `f` = f32, `i` = i32, `u` = u8).
    pub dt: String,
    /// `rows * cols` values, row-major.
    pub data: Vec<f64>,
}

impl FsMatrix {
    /// A `d` (f64) matrix; `data` must hold `rows * cols` values (checked by the writers'
    /// callers, not here).
    #[must_use]
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Self {
        Self { rows, cols, dt: "d".to_string(), data }
    }

    /// The value at `(r, c)`, or `None` outside the matrix.
    #[must_use]
    pub fn get(&self, r: usize, c: usize) -> Option<f64> {
        if r < self.rows && c < self.cols {
            self.data.get(r.checked_mul(self.cols)?.checked_add(c)?).copied()
        } else {
            None
        }
    }

    /// True when `data` holds exactly `rows * cols` values.
    #[must_use]
    pub fn is_consistent(&self) -> bool {
        self.rows.checked_mul(self.cols) == Some(self.data.len())
    }
}

/// One value in a [`FileStorage`].
#[derive(Debug, Clone, PartialEq)]
pub enum FsNode {
    /// A dense matrix.
    Matrix(FsMatrix),
    /// An integer scalar.
    Int(i64),
    /// A real scalar.
    Real(f64),
    /// A string.
    Str(String),
    /// A sequence of values.
    Seq(Vec<FsNode>),
    /// A mapping other than a matrix, entries in file order.
    Map(Vec<(String, FsNode)>),
}

impl Drop for FsNode {
    /// Drops nested sequences and mappings with an explicit stack, so that no depth of
    /// nesting (whatever `--limit nesting` allows) can overflow the call stack.
    fn drop(&mut self) {
        fn take_children(node: &mut FsNode, stack: &mut Vec<FsNode>) {
            match node {
                FsNode::Seq(items) => stack.append(items),
                FsNode::Map(entries) => stack.extend(std::mem::take(entries).into_iter().map(|(_, v)| v)),
                _ => {}
            }
        }
        let mut stack = Vec::new();
        take_children(self, &mut stack);
        while let Some(mut node) = stack.pop() {
            take_children(&mut node, &mut stack);
        }
    }
}

impl FsNode {
    /// The value as a real number, for `Int` and `Real`.
    #[must_use]
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            FsNode::Int(i) => Some(*i as f64),
            FsNode::Real(r) => Some(*r),
            _ => None,
        }
    }

    /// All numbers held by a matrix, a numeric sequence or a scalar, in order.
    #[must_use]
    pub fn numbers(&self) -> Option<Vec<f64>> {
        match self {
            FsNode::Matrix(m) => Some(m.data.clone()),
            FsNode::Seq(items) => items.iter().map(FsNode::as_f64).collect(),
            other => other.as_f64().map(|v| vec![v]),
        }
    }

    /// A short description of the kind of value, for error messages.
    #[must_use]
    pub fn kind(&self) -> String {
        match self {
            FsNode::Matrix(m) => format!("a {}x{} matrix", m.rows, m.cols),
            FsNode::Int(_) | FsNode::Real(_) => "a scalar".to_string(),
            FsNode::Str(_) => "a string".to_string(),
            FsNode::Seq(s) => format!("a sequence of {}", s.len()),
            FsNode::Map(_) => "a mapping".to_string(),
        }
    }
}

/// The top-level entries of an OpenCV FileStorage file, in file order, with an index by name.
#[derive(Debug, Clone, Default)]
pub struct FileStorage {
    /// Where it came from (a file name), used in error messages.
    pub source: String,
    /// `name → value`, in file order; names are unique.
    entries: Vec<(String, FsNode)>,
    /// `name → position in entries`.
    index: HashMap<String, usize>,
}

impl PartialEq for FileStorage {
    fn eq(&self, other: &Self) -> bool {
        self.source == other.source && self.entries == other.entries
    }
}

impl FileStorage {
    /// An empty storage named `source`.
    #[must_use]
    pub fn new(source: impl Into<String>) -> Self {
        Self { source: source.into(), entries: Vec::new(), index: HashMap::new() }
    }

    /// The entries, in file order.
    #[must_use]
    pub fn entries(&self) -> &[(String, FsNode)] {
        &self.entries
    }

    /// The names of the entries, in file order.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(k, _)| k.as_str())
    }

    /// The value stored under `key`.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<&FsNode> {
        self.index.get(key).and_then(|&i| self.entries.get(i)).map(|(_, v)| v)
    }

    /// Stores `node` under `key`, replacing an existing entry in place.
    pub fn insert(&mut self, key: impl Into<String>, node: FsNode) {
        let key = key.into();
        if let Some(slot) = self.index.get(&key).and_then(|&i| self.entries.get_mut(i)) {
            slot.1 = node;
        } else {
            self.index.insert(key.clone(), self.entries.len());
            self.entries.push((key, node));
        }
    }

    /// The matrix under `key`, which must be `rows`×`cols` (with `rows * cols` values).
    pub fn matrix(&self, key: &str, rows: usize, cols: usize) -> Result<&FsMatrix, RigError> {
        match self.get(key) {
            None => Err(RigError::MissingKey { source_name: self.source.clone(), key: key.to_string() }),
            Some(FsNode::Matrix(m)) if m.rows == rows && m.cols == cols && m.is_consistent() => Ok(m),
            Some(other) => Err(RigError::KeyShape {
                source_name: self.source.clone(),
                key: key.to_string(),
                got: match other {
                    FsNode::Matrix(m) if !m.is_consistent() => {
                        format!("a {}x{} matrix with {} values", m.rows, m.cols, m.data.len())
                    }
                    FsNode::Matrix(m) => format!("{}x{}", m.rows, m.cols),
                    _ => other.kind(),
                },
                want: format!("{rows}x{cols}"),
            }),
        }
    }

    /// The numbers under `key` (matrix, sequence or scalar), `None` if the key is absent.
    pub fn numbers(&self, key: &str) -> Result<Option<Vec<f64>>, RigError> {
        match self.get(key) {
            None => Ok(None),
            Some(node) => node.numbers().map(Some).ok_or_else(|| RigError::KeyShape {
                source_name: self.source.clone(),
                key: key.to_string(),
                got: node.kind(),
                want: "numbers".to_string(),
            }),
        }
    }

    /// Reads a file, YAML or XML by its content; the size is checked against
    /// [`Limit::TextBytes`] first. Errors name the file as given.
    pub fn read(path: &Path) -> Result<Self, RigError> {
        let text = limits::read_text(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses YAML or XML, chosen by the first non-blank characters. `source` names the
    /// text in errors. This is the entry point for text that is not in a file (and for fuzzing).
    pub fn parse(text: &str, source: &str) -> Result<Self, RigError> {
        if looks_like_xml(text) {
            Self::parse_xml(text, source)
        } else {
            Self::parse_yaml(text, source)
        }
    }

    /// Parses the YAML dialect `cv2.FileStorage` writes.
    pub fn parse_yaml(text: &str, source: &str) -> Result<Self, RigError> {
        limits::check(source, u64::try_from(text.len()).unwrap_or(u64::MAX), Limit::TextBytes)?;
        let lines = logical_lines(text, source)?;
        let entries = parse_yaml_lines(&lines, source)?;
        Ok(Self::from_parsed(source, entries))
    }

    /// Parses the XML dialect `cv2.FileStorage` writes.
    pub fn parse_xml(text: &str, source: &str) -> Result<Self, RigError> {
        limits::check(source, u64::try_from(text.len()).unwrap_or(u64::MAX), Limit::TextBytes)?;
        let entries = XmlParser::new(text, source).document()?;
        Ok(Self::from_parsed(source, entries))
    }

    /// Entries already known to have unique names.
    fn from_parsed(source: &str, entries: Vec<(String, FsNode)>) -> Self {
        let index = entries.iter().enumerate().map(|(i, (k, _))| (k.clone(), i)).collect();
        Self { source: source.to_string(), entries, index }
    }

    /// Writes YAML that `cv2.FileStorage` reads (`%YAML:1.0`, `!!opencv-matrix`).
    #[must_use]
    pub fn to_yaml_string(&self) -> String {
        let mut out = String::from("%YAML:1.0\n---\n");
        for (k, v) in &self.entries {
            write_yaml_entry(&mut out, k, v, 0);
        }
        out
    }

    /// Writes XML that `cv2.FileStorage` reads (`<opencv_storage>`, `type_id="opencv-matrix"`).
    #[must_use]
    pub fn to_xml_string(&self) -> String {
        let mut out = String::from("<?xml version=\"1.0\"?>\n<opencv_storage>\n");
        for (k, v) in &self.entries {
            write_xml_entry(&mut out, k, v, 0);
        }
        out.push_str("</opencv_storage>\n");
        out
    }
}

fn looks_like_xml(text: &str) -> bool {
    text.trim_start_matches('\u{feff}').trim_start().starts_with('<')
}

fn parse_err(source: &str, line: usize, message: &str) -> RigError {
    RigError::Parse { source_name: source.to_string(), line, message: message.to_string() }
}

/// At most 60 characters of user text, for messages (a 1 MB key is not echoed whole).
fn short(s: &str) -> String {
    const MAX: usize = 60;
    match s.char_indices().nth(MAX) {
        None => s.to_string(),
        Some((cut, _)) => format!("{}…", &s[..cut]),
    }
}

/// A number for a message: plain when short, in exponent form when huge or tiny.
pub(crate) fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-6..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Refuses a mapping nested `depth` levels deep when that is over [`Limit::Nesting`].
fn check_depth(source: &str, line: usize, what: &str, depth: usize) -> Result<(), RigError> {
    let depth = u64::try_from(depth).unwrap_or(u64::MAX);
    limits::check(&format!("{source}:{line}: {what}"), depth, Limit::Nesting).map_err(RigError::from)
}

/// Adds `(key, node)` to a mapping under construction; a repeated key is an error.
fn push_unique(
    entries: &mut Vec<(String, FsNode)>,
    seen: &mut HashSet<String>,
    key: String,
    node: FsNode,
    source: &str,
    line: usize,
) -> Result<(), RigError> {
    if !seen.insert(key.clone()) {
        return Err(parse_err(source, line, &format!("duplicate key {}", short(&key))));
    }
    entries.push((key, node));
    Ok(())
}

// ---------------------------------------------------------------- YAML reading

/// One YAML line after joining flow sequences that span lines.
struct Line {
    number: usize,
    indent: usize,
    text: String,
}

/// Drops headers, comments and blanks; joins lines while a `[` is open.
fn logical_lines(text: &str, source: &str) -> Result<Vec<Line>, RigError> {
    let mut out: Vec<Line> = Vec::new();
    let mut open: Option<(Line, i64)> = None;
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        let raw = if i == 0 { raw.trim_start_matches('\u{feff}') } else { raw };
        if let Some((mut line, depth)) = open.take() {
            line.text.push(' ');
            line.text.push_str(raw.trim());
            let depth = depth + bracket_depth(raw);
            if depth > 0 {
                open = Some((line, depth));
            } else {
                out.push(line);
            }
            continue;
        }
        let trimmed = raw.trim();
        if trimmed.is_empty()
            || trimmed.starts_with('#')
            || trimmed.starts_with('%')
            || trimmed == "---"
            || trimmed == "..."
        {
            continue;
        }
        if raw.starts_with('\t') {
            return Err(parse_err(source, number, "tab indentation"));
        }
        let indent = raw.len() - raw.trim_start().len();
        let line = Line { number, indent, text: trimmed.to_string() };
        let depth = bracket_depth(raw);
        if depth > 0 {
            open = Some((line, depth));
        } else {
            out.push(line);
        }
    }
    if let Some((line, _)) = open {
        return Err(parse_err(source, line.number, "'[' is not closed before the end of the file"));
    }
    Ok(out)
}

/// Net count of `[` minus `]` outside quotes.
fn bracket_depth(s: &str) -> i64 {
    let mut depth = 0i64;
    let mut quote = false;
    for c in s.chars() {
        match c {
            '"' => quote = !quote,
            '[' if !quote => depth += 1,
            ']' if !quote => depth -= 1,
            _ => {}
        }
    }
    depth
}

/// A block mapping being read: its indentation, its entries, and the key that owns it.
struct YamlFrame {
    indent: usize,
    entries: Vec<(String, FsNode)>,
    seen: HashSet<String>,
    /// `(key, tag, line)` of the parent entry this mapping is the value of; `None` at the top.
    owner: Option<(String, Option<String>, usize)>,
}

impl YamlFrame {
    fn new(indent: usize, owner: Option<(String, Option<String>, usize)>) -> Self {
        Self { indent, entries: Vec::new(), seen: HashSet::new(), owner }
    }
}

/// Closes the innermost mapping and stores it in its parent.
fn close_yaml_frame(stack: &mut Vec<YamlFrame>, source: &str) -> Result<(), RigError> {
    let Some(frame) = stack.pop() else { return Ok(()) };
    let Some((key, tag, line)) = frame.owner else { return Ok(()) };
    let node = if tag.as_deref() == Some("opencv-matrix") {
        FsNode::Matrix(map_to_matrix(&key, frame.entries, source, line)?)
    } else {
        FsNode::Map(frame.entries)
    };
    match stack.last_mut() {
        Some(parent) => push_unique(&mut parent.entries, &mut parent.seen, key, node, source, line),
        None => Ok(()),
    }
}

/// The top-level mapping of the logical lines, read with an explicit stack of open mappings.
fn parse_yaml_lines(lines: &[Line], source: &str) -> Result<Vec<(String, FsNode)>, RigError> {
    let mut stack = vec![YamlFrame::new(0, None)];
    for (i, line) in lines.iter().enumerate() {
        while stack.len() > 1 && stack.last().is_some_and(|f| line.indent < f.indent) {
            close_yaml_frame(&mut stack, source)?;
        }
        let Some(top) = stack.last_mut() else { break };
        if line.indent != top.indent {
            return Err(parse_err(source, line.number, "unexpected indentation"));
        }
        if line.text.starts_with("- ") || line.text == "-" {
            return Err(parse_err(source, line.number, "block sequences ('- item') are not supported"));
        }
        let (key, rest) =
            split_key(&line.text).ok_or_else(|| parse_err(source, line.number, "expected 'key: value'"))?;
        let (tag, rest) = match rest.strip_prefix("!!") {
            Some(t) => {
                let (tag, r) = t.split_once(char::is_whitespace).unwrap_or((t, ""));
                (Some(tag.to_string()), r.trim())
            }
            None => (None, rest),
        };
        if rest.is_empty() {
            let child_indent = match lines.get(i + 1) {
                Some(next) if next.indent > line.indent => next.indent,
                _ => return Err(parse_err(source, line.number, &format!("key {} has no value", short(&key)))),
            };
            check_depth(source, line.number, &format!("key {}", short(&key)), stack.len() + 1)?;
            stack.push(YamlFrame::new(child_indent, Some((key, tag, line.number))));
        } else {
            let node = parse_flow_value(rest, source, line.number)?;
            push_unique(&mut top.entries, &mut top.seen, key, node, source, line.number)?;
        }
    }
    while stack.len() > 1 {
        close_yaml_frame(&mut stack, source)?;
    }
    Ok(stack.pop().map(|f| f.entries).unwrap_or_default())
}

/// Splits `key: rest` at the first `: ` (or a trailing `:`), outside quotes.
fn split_key(text: &str) -> Option<(String, &str)> {
    let (key, rest) = if let Some(stripped) = text.strip_prefix('"') {
        let end = stripped.find('"')?;
        let after = stripped.get(end + 1..)?.trim_start().strip_prefix(':')?;
        (stripped.get(..end)?.to_string(), after)
    } else {
        let idx = text.find(": ").or_else(|| text.ends_with(':').then(|| text.len() - 1))?;
        (text.get(..idx)?.trim().to_string(), text.get(idx + 1..)?)
    };
    // FileStorage names: a letter or `_` first, then letters, digits, `_`, `-`, `.`
    // (and spaces inside quotes). Anything else is not a key, so every key read can be written back.
    let quoted = text.starts_with('"');
    let first_ok = key.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    let rest_ok =
        key.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') || (quoted && c == ' '));
    if !(first_ok && rest_ok) {
        return None;
    }
    Some((key, rest.trim()))
}

fn parse_flow_value(text: &str, source: &str, line: usize) -> Result<FsNode, RigError> {
    let t = text.trim();
    if let Some(inner) = t.strip_prefix('[') {
        let inner =
            inner.strip_suffix(']').ok_or_else(|| parse_err(source, line, "flow sequence does not end with ']'"))?;
        if inner.contains('[') || inner.contains('{') {
            return Err(parse_err(source, line, "nested flow collections are not supported"));
        }
        let items =
            split_commas(inner).into_iter().filter(|s| !s.trim().is_empty()).map(|s| parse_scalar(s.trim())).collect();
        return Ok(FsNode::Seq(items));
    }
    if t.starts_with('{') {
        return Err(parse_err(source, line, "flow mappings ('{ ... }') are not supported"));
    }
    Ok(parse_scalar(t))
}

fn split_commas(s: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let mut quote = false;
    let mut start = 0;
    for (i, c) in s.char_indices() {
        match c {
            '"' => quote = !quote,
            ',' if !quote => {
                parts.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&s[start..]);
    parts
}

/// A scalar: quoted string, `.Inf`/`.Nan`, integer, real, or a plain string.
fn parse_scalar(t: &str) -> FsNode {
    if let Some(inner) = t.strip_prefix('"').and_then(|r| r.strip_suffix('"')) {
        return FsNode::Str(unescape(inner));
    }
    if let Some(inner) = t.strip_prefix('\'').and_then(|r| r.strip_suffix('\'')) {
        return FsNode::Str(inner.replace("''", "'"));
    }
    match t {
        ".Inf" | ".inf" | "+.Inf" => return FsNode::Real(f64::INFINITY),
        "-.Inf" | "-.inf" => return FsNode::Real(f64::NEG_INFINITY),
        ".Nan" | ".nan" | ".NaN" => return FsNode::Real(f64::NAN),
        _ => {}
    }
    if let Ok(i) = t.parse::<i64>() {
        return FsNode::Int(i);
    }
    if t.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '+' || c == '.') {
        if let Ok(r) = t.parse::<f64>() {
            return FsNode::Real(r);
        }
    }
    FsNode::Str(t.to_string())
}

fn unescape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\\' {
            match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some(other) => out.push(other),
                None => out.push('\\'),
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The element type of an OpenCV `dt` code: its name and the range of its values
/// (`None` for floating point).
fn dt_range(code: char) -> Option<(&'static str, Option<(f64, f64)>)> {
    Some(match code {
        'u' => ("8-bit unsigned", Some((0.0, 255.0))),
        'c' => ("8-bit signed", Some((-128.0, 127.0))),
        'w' => ("16-bit unsigned", Some((0.0, 65535.0))),
        's' => ("16-bit signed", Some((-32768.0, 32767.0))),
        'i' => ("32-bit signed", Some((-2_147_483_648.0, 2_147_483_647.0))),
        'f' | 'h' | 'd' => ("floating-point", None),
        _ => return None,
    })
}

fn map_to_matrix(key: &str, map: Vec<(String, FsNode)>, source: &str, line: usize) -> Result<FsMatrix, RigError> {
    let key = short(key);
    let err = |message: String| parse_err(source, line, &format!("matrix {key}: {message}"));
    let field = |name: &str| map.iter().find(|(k, _)| k == name).map(|(_, v)| v);
    let dim = |name: &str| -> Result<usize, RigError> {
        match field(name) {
            Some(FsNode::Int(n)) if *n >= 0 => usize::try_from(*n).map_err(|_| err(format!("{name} {n} is too large"))),
            Some(FsNode::Int(n)) => Err(err(format!("{name} must be a count (0 or more), got {n}"))),
            Some(other) => Err(err(format!("{name} must be a whole number, got {}", other.kind()))),
            None => Err(err(format!("{name} is missing"))),
        }
    };
    let rows = dim("rows")?;
    let cols = dim("cols")?;
    let dt = match field("dt") {
        Some(FsNode::Str(s)) => s.clone(),
        Some(FsNode::Int(i)) => i.to_string(),
        Some(other) => return Err(err(format!("dt must be a type code such as d, got {}", other.kind()))),
        None => return Err(err("dt is missing".to_string())),
    };
    // `dt` is `[channels]type`, e.g. `d` or `3f`.
    let digits = dt.len() - dt.trim_start_matches(|c: char| c.is_ascii_digit()).len();
    let (channels, code) = dt.split_at(digits);
    let mut code_chars = code.chars();
    let (Some(code), None) = (code_chars.next(), code_chars.next()) else {
        return Err(err(format!("dt {} is not an OpenCV type (u, c, w, s, i, f, h, d)", short(&dt))));
    };
    let Some((type_name, range)) = dt_range(code) else {
        return Err(err(format!("dt {} is not an OpenCV type (u, c, w, s, i, f, h, d)", short(&dt))));
    };
    if !(channels.is_empty() || channels == "1") {
        return Err(err(format!(
            "dt {} has {channels} channels; multi-channel matrices are not supported",
            short(&dt)
        )));
    }
    let data = match field("data") {
        Some(node) => node.numbers(),
        None => return Err(err("data is missing".to_string())),
    }
    .ok_or_else(|| err("data must be numbers".to_string()))?;
    let need = rows.checked_mul(cols);
    if need != Some(data.len()) {
        let need = need.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string());
        return Err(err(format!("{} data values, {rows}x{cols} needs {need}", data.len())));
    }
    let as_u64 = |n: usize| u64::try_from(n).unwrap_or(u64::MAX);
    limits::check_pixels(&format!("{source}:{line}: matrix {key}"), as_u64(rows), as_u64(cols))?;
    if let Some((lo, hi)) = range {
        if let Some((i, v)) = data.iter().enumerate().find(|(_, v)| !(v.fract() == 0.0 && (lo..=hi).contains(*v))) {
            return Err(err(format!(
                "data value {i} is {}, but dt {dt} holds {type_name} integers {lo}..={hi}",
                num(*v)
            )));
        }
    } else if code != 'd' {
        if let Some((i, v)) = data.iter().enumerate().find(|(_, v)| v.is_finite() && v.abs() > f64::from(f32::MAX)) {
            return Err(err(format!("data value {i} is {}, too large for dt {dt} (32-bit float)", num(*v))));
        }
    }
    Ok(FsMatrix { rows, cols, dt, data })
}

// ---------------------------------------------------------------- XML reading

/// Line numbers of byte offsets in O(log lines), from a table of line starts.
struct LineIndex {
    starts: Vec<usize>,
}

impl LineIndex {
    fn new(text: &str) -> Self {
        let mut starts = vec![0];
        starts.extend(text.bytes().enumerate().filter(|&(_, b)| b == b'\n').map(|(i, _)| i + 1));
        Self { starts }
    }

    /// The 1-based line holding byte `pos`.
    fn line(&self, pos: usize) -> usize {
        self.starts.partition_point(|&s| s <= pos).max(1)
    }
}

/// An element being read: its name, `type_id`, line, text and child entries.
struct XmlFrame {
    name: String,
    is_matrix: bool,
    line: usize,
    text: String,
    children: Vec<(String, FsNode)>,
    seen: HashSet<String>,
}

impl XmlFrame {
    /// The value of the closed element.
    fn finish(self, source: &str) -> Result<FsNode, RigError> {
        if self.is_matrix {
            return Ok(FsNode::Matrix(map_to_matrix(&self.name, self.children, source, self.line)?));
        }
        if !self.children.is_empty() {
            return Ok(FsNode::Map(self.children));
        }
        let tokens = xml_tokens(&self.text);
        Ok(match tokens.as_slice() {
            [] => FsNode::Str(String::new()),
            [one] => xml_scalar(one),
            many => FsNode::Seq(many.iter().map(|t| xml_scalar(t)).collect()),
        })
    }
}

/// An opening tag: `<name attrs>` or `<name attrs/>`.
struct Tag {
    name: String,
    is_matrix: bool,
    self_closing: bool,
    line: usize,
}

struct XmlParser<'a> {
    text: &'a str,
    pos: usize,
    source: &'a str,
    lines: LineIndex,
}

impl<'a> XmlParser<'a> {
    fn new(text: &'a str, source: &'a str) -> Self {
        Self { text, pos: 0, source, lines: LineIndex::new(text) }
    }

    fn err_at(&self, pos: usize, message: &str) -> RigError {
        parse_err(self.source, self.lines.line(pos), message)
    }

    fn err(&self, message: &str) -> RigError {
        self.err_at(self.pos, message)
    }

    fn rest(&self) -> &'a str {
        self.text.get(self.pos..).unwrap_or("")
    }

    /// Skips whitespace, a BOM, `<?...?>` declarations and `<!-- -->` comments.
    fn skip_misc(&mut self) -> Result<(), RigError> {
        loop {
            let r = self.rest();
            let trimmed = r.trim_start_matches(|c: char| c.is_whitespace() || c == '\u{feff}');
            self.pos += r.len() - trimmed.len();
            let (open, close) = if trimmed.starts_with("<?") {
                ("<?", "?>")
            } else if trimmed.starts_with("<!--") {
                ("<!--", "-->")
            } else {
                return Ok(());
            };
            match trimmed[open.len()..].find(close) {
                Some(end) => self.pos += open.len() + end + close.len(),
                None => return Err(self.err(&format!("{open} is not closed"))),
            }
        }
    }

    /// Reads an opening tag at `pos` (which holds `<`).
    fn open_tag(&mut self) -> Result<Tag, RigError> {
        let start = self.pos;
        let r = self.rest();
        let end = r.find('>').ok_or_else(|| self.err("tag is not closed with '>'"))?;
        let inner = &r[1..end];
        self.pos += end + 1;
        let (inner, self_closing) = match inner.strip_suffix('/') {
            Some(t) => (t.trim(), true),
            None => (inner.trim(), false),
        };
        let (name, attrs) = inner.split_once(char::is_whitespace).unwrap_or((inner, ""));
        if name.is_empty() || name.starts_with(['!', '/', '<']) {
            return Err(self.err_at(start, &format!("'<{}' is not an element", short(inner))));
        }
        let is_matrix = attribute(attrs, "type_id").as_deref() == Some("opencv-matrix");
        Ok(Tag { name: name.to_string(), is_matrix, self_closing, line: self.lines.line(start) })
    }

    /// The entries of the whole document, read with an explicit stack of open elements.
    fn document(&mut self) -> Result<Vec<(String, FsNode)>, RigError> {
        self.skip_misc()?;
        if !self.rest().starts_with('<') {
            return Err(self.err("expected '<opencv_storage>'"));
        }
        let root = self.open_tag()?;
        if root.name != "opencv_storage" {
            return Err(parse_err(
                self.source,
                root.line,
                &format!("root element is <{}>, expected <opencv_storage>", short(&root.name)),
            ));
        }
        if root.self_closing {
            return self.end_of_document(Vec::new());
        }
        let frame = |tag: Tag| XmlFrame {
            name: tag.name,
            is_matrix: tag.is_matrix,
            line: tag.line,
            text: String::new(),
            children: Vec::new(),
            seen: HashSet::new(),
        };
        let mut stack = vec![frame(root)];
        loop {
            let r = self.rest();
            let Some(lt) = r.find('<') else {
                let name = stack.last().map_or(String::new(), |f| short(&f.name));
                let line = stack.last().map_or(1, |f| f.line);
                return Err(parse_err(self.source, line, &format!("element <{name}> is not closed")));
            };
            if let Some(top) = stack.last_mut() {
                top.text.push_str(&r[..lt]);
            }
            self.pos += lt;
            let r = self.rest();
            if r.starts_with("<!--") || r.starts_with("<?") {
                self.skip_misc()?;
            } else if let Some(after) = r.strip_prefix("</") {
                let close = after.find('>').ok_or_else(|| self.err("end tag is not closed with '>'"))?;
                let closing = after[..close].trim();
                let Some(top) = stack.pop() else { return Err(self.err("end tag without an element")) };
                if closing != top.name {
                    return Err(self.err(&format!("</{}> closes <{}>", short(closing), short(&top.name))));
                }
                self.pos += 2 + close + 1;
                let Some(parent) = stack.last_mut() else {
                    // </opencv_storage>: the root's children are the entries.
                    return self.end_of_document(top.children);
                };
                let (name, line) = (top.name.clone(), top.line);
                let node = top.finish(self.source)?;
                push_unique(&mut parent.children, &mut parent.seen, name, node, self.source, line)?;
            } else {
                let tag = self.open_tag()?;
                if tag.self_closing {
                    let Some(parent) = stack.last_mut() else { return Err(self.err("element outside the root")) };
                    let node = if tag.is_matrix {
                        FsNode::Matrix(map_to_matrix(&tag.name, Vec::new(), self.source, tag.line)?)
                    } else {
                        FsNode::Str(String::new())
                    };
                    push_unique(&mut parent.children, &mut parent.seen, tag.name, node, self.source, tag.line)?;
                } else {
                    check_depth(self.source, tag.line, &format!("element <{}>", short(&tag.name)), stack.len() + 1)?;
                    stack.push(frame(tag));
                }
            }
        }
    }

    /// After the root closes only comments and declarations may follow.
    fn end_of_document(&mut self, entries: Vec<(String, FsNode)>) -> Result<Vec<(String, FsNode)>, RigError> {
        self.skip_misc()?;
        if !self.rest().is_empty() {
            return Err(self.err("text after </opencv_storage>"));
        }
        Ok(entries)
    }
}

/// The value of attribute `name` in a tag's attribute text.
fn attribute(attrs: &str, name: &str) -> Option<String> {
    let mut rest = attrs;
    loop {
        let idx = rest.find(name)?;
        let before_ok = rest[..idx].chars().next_back().is_none_or(char::is_whitespace);
        let after = rest[idx + name.len()..].trim_start();
        if let (true, Some(value)) = (before_ok, after.strip_prefix('=')) {
            let value = value.trim_start();
            let q = value.chars().next()?;
            if q != '"' && q != '\'' {
                return None;
            }
            let inner = &value[1..];
            let end = inner.find(q)?;
            return Some(inner[..end].to_string());
        }
        rest = &rest[idx + name.len()..];
    }
}

fn xml_unescape(s: &str) -> String {
    if !s.contains('&') {
        return s.to_string();
    }
    s.replace("&lt;", "<").replace("&gt;", ">").replace("&quot;", "\"").replace("&apos;", "'").replace("&amp;", "&")
}

/// Whitespace-separated tokens; a double-quoted token may hold spaces.
fn xml_tokens(text: &str) -> Vec<String> {
    let mut tokens = Vec::new();
    let mut cur = String::new();
    let mut quote = false;
    for c in text.chars() {
        if c == '"' {
            cur.push(c);
            quote = !quote;
        } else if c.is_whitespace() && !quote {
            if !cur.is_empty() {
                tokens.push(std::mem::take(&mut cur));
            }
        } else {
            cur.push(c);
        }
    }
    if !cur.is_empty() {
        tokens.push(cur);
    }
    tokens
}

/// A scalar token of XML text: a quoted string is entity-unescaped, not backslash-unescaped.
fn xml_scalar(token: &str) -> FsNode {
    if let Some(inner) = token.strip_prefix('"').and_then(|r| r.strip_suffix('"')) {
        return FsNode::Str(xml_unescape(inner));
    }
    parse_scalar(&xml_unescape(token))
}

// ---------------------------------------------------------------- writing

/// A real as OpenCV reads it back exactly (shortest round-trip digits).
fn fmt_real(v: f64) -> String {
    if v.is_nan() {
        ".Nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 { ".Inf" } else { "-.Inf" }.to_string()
    } else {
        // `{:?}` always writes a '.' or an exponent, so OpenCV parses it as a real.
        format!("{v:?}")
    }
}

fn fmt_scalar_yaml(node: &FsNode) -> String {
    match node {
        FsNode::Int(i) => i.to_string(),
        FsNode::Real(r) => fmt_real(*r),
        FsNode::Str(s) => format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")),
        _ => String::new(),
    }
}

/// A key as YAML writes it: plain when it is an OpenCV-style name, else quoted (so it reads back).
fn yaml_key(key: &str) -> std::borrow::Cow<'_, str> {
    let plain = key.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && key.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if plain {
        key.into()
    } else {
        format!("\"{key}\"").into()
    }
}

fn write_yaml_entry(out: &mut String, key: &str, node: &FsNode, indent: usize) {
    let pad = " ".repeat(indent);
    let key = yaml_key(key);
    let key = key.as_ref();
    match node {
        FsNode::Matrix(m) => {
            let inner = " ".repeat(indent + 3);
            let _ = writeln!(out, "{pad}{key}: !!opencv-matrix");
            let _ = writeln!(out, "{inner}rows: {}", m.rows);
            let _ = writeln!(out, "{inner}cols: {}", m.cols);
            let _ = writeln!(out, "{inner}dt: {}", m.dt);
            let values: Vec<String> = m.data.iter().map(|&v| fmt_real(v)).collect();
            let _ = write!(out, "{inner}data: [");
            for (i, chunk) in values.chunks(4).enumerate() {
                if i > 0 {
                    let _ = write!(out, ",\n{inner}    ");
                }
                let _ = write!(out, " {}", chunk.join(", "));
            }
            out.push_str(" ]\n");
        }
        FsNode::Seq(items) => {
            let values: Vec<String> = items.iter().map(fmt_scalar_yaml).collect();
            let _ = writeln!(out, "{pad}{key}: [ {} ]", values.join(", "));
        }
        FsNode::Map(entries) => {
            let _ = writeln!(out, "{pad}{key}:");
            for (k, v) in entries {
                write_yaml_entry(out, k, v, indent + 3);
            }
        }
        scalar => {
            let _ = writeln!(out, "{pad}{key}: {}", fmt_scalar_yaml(scalar));
        }
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn fmt_scalar_xml(node: &FsNode) -> String {
    match node {
        FsNode::Str(s) => format!("\"{}\"", xml_escape(s)),
        other => fmt_scalar_yaml(other),
    }
}

fn write_xml_entry(out: &mut String, key: &str, node: &FsNode, indent: usize) {
    let pad = " ".repeat(indent);
    match node {
        FsNode::Matrix(m) => {
            let inner = " ".repeat(indent + 2);
            let _ = writeln!(out, "{pad}<{key} type_id=\"opencv-matrix\">");
            let _ = writeln!(out, "{inner}<rows>{}</rows>", m.rows);
            let _ = writeln!(out, "{inner}<cols>{}</cols>", m.cols);
            let _ = writeln!(out, "{inner}<dt>{}</dt>", m.dt);
            let _ = write!(out, "{inner}<data>");
            for chunk in m.data.chunks(4) {
                let values: Vec<String> = chunk.iter().map(|&v| fmt_real(v)).collect();
                let _ = write!(out, "\n{inner}  {}", values.join(" "));
            }
            let _ = writeln!(out, "</data></{key}>");
        }
        FsNode::Seq(items) => {
            let values: Vec<String> = items.iter().map(fmt_scalar_xml).collect();
            let _ = writeln!(out, "{pad}<{key}>{}</{key}>", values.join(" "));
        }
        FsNode::Map(entries) => {
            let _ = writeln!(out, "{pad}<{key}>");
            for (k, v) in entries {
                write_xml_entry(out, k, v, indent + 2);
            }
            let _ = writeln!(out, "{pad}</{key}>");
        }
        scalar => {
            let _ = writeln!(out, "{pad}<{key}>{}</{key}>", fmt_scalar_xml(scalar));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const YAML: &str = "%YAML:1.0\n---\nM1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1.7541123627841946e+03, 0., 6.4538474154275900e+02, 0.,\n       1.7529027557721547e+03, 5.2949022809895587e+02, 0., 0., 1. ]\nrms: 1.5e-01\nflags: 14\nwhen: \"Fri Jan  3 10:00:00 2025\"\nsize: [ 1280, 1024 ]\nnested:\n   a: 1\n   b: !!opencv-matrix\n      rows: 1\n      cols: 2\n      dt: f\n      data: [ .5, -2. ]\n";

    #[test]
    fn parses_opencv_yaml_with_multiline_data() {
        let fs = FileStorage::parse_yaml(YAML, "t.yml").unwrap();
        let m = fs.matrix("M1", 3, 3).unwrap();
        assert_eq!(m.get(0, 0), Some(1754.1123627841946));
        assert_eq!(m.get(1, 2), Some(529.490_228_098_955_9));
        assert_eq!(m.get(2, 2), Some(1.0));
        assert_eq!(fs.get("rms"), Some(&FsNode::Real(0.15)));
        assert_eq!(fs.get("flags"), Some(&FsNode::Int(14)));
        assert_eq!(fs.get("when"), Some(&FsNode::Str("Fri Jan  3 10:00:00 2025".into())));
        assert_eq!(fs.numbers("size").unwrap(), Some(vec![1280.0, 1024.0]));
        let FsNode::Map(nested) = fs.get("nested").unwrap() else { panic!("nested is not a map") };
        assert_eq!(nested[0], ("a".to_string(), FsNode::Int(1)));
        assert_eq!(nested[1].1, FsNode::Matrix(FsMatrix { rows: 1, cols: 2, dt: "f".into(), data: vec![0.5, -2.0] }));
    }

    #[test]
    fn shape_error_names_file_and_key() {
        let fs = FileStorage::parse_yaml(YAML, "caliInfo.yml").unwrap();
        let e = fs.matrix("M1", 3, 1).unwrap_err().to_string();
        assert_eq!(e, "caliInfo.yml: key M1 is 3x3, expected 3x1");
        let e = fs.matrix("M9", 3, 3).unwrap_err().to_string();
        assert!(e.contains("caliInfo.yml") && e.contains("M9"), "{e}");
    }

    #[test]
    fn yaml_errors_carry_the_line() {
        let bad = "%YAML:1.0\n---\nM1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 2.\n";
        let e = FileStorage::parse_yaml(bad, "x.yml").unwrap_err().to_string();
        assert!(e.starts_with("x.yml:7: ") && e.contains('['), "{e}");
        let bad = "%YAML:1.0\n---\nM1: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [ 1., 2. ]\n";
        let e = FileStorage::parse_yaml(bad, "x.yml").unwrap_err().to_string();
        assert!(e.contains("2x2 needs 4"), "{e}");
        let e = FileStorage::parse_yaml("a:\n  - 1\n", "x.yml").unwrap_err().to_string();
        assert!(e.starts_with("x.yml:2: "), "{e}");
    }

    #[test]
    fn parses_opencv_xml() {
        let xml = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<M1 type_id=\"opencv-matrix\">\n  <rows>2</rows>\n  <cols>2</cols>\n  <dt>d</dt>\n  <data>\n    1. 2.5e+00\n    -3 4.</data></M1>\n<!-- a comment -->\n<rms>0.25</rms>\n<name>\"a b &amp; c\"</name>\n<size>640 480</size>\n</opencv_storage>\n";
        let fs = FileStorage::parse(xml, "c.xml").unwrap();
        assert_eq!(fs.matrix("M1", 2, 2).unwrap().data, vec![1.0, 2.5, -3.0, 4.0]);
        assert_eq!(fs.get("rms").and_then(FsNode::as_f64), Some(0.25));
        assert_eq!(fs.get("name"), Some(&FsNode::Str("a b & c".into())));
        assert_eq!(fs.numbers("size").unwrap(), Some(vec![640.0, 480.0]));
        let e = FileStorage::parse_xml("<opencv_storage><a>1</b></opencv_storage>", "c.xml").unwrap_err();
        assert!(e.to_string().contains("</b>"), "{e}");
    }

    fn sample() -> FileStorage {
        let mut fs = FileStorage::new("s");
        fs.insert("K", FsNode::Matrix(FsMatrix::new(3, 3, (0..9).map(|i| f64::from(i) * 0.1 + 1e-9).collect())));
        fs.insert("T", FsNode::Matrix(FsMatrix::new(3, 1, vec![-108.18012009065924, 1e-20, f64::INFINITY])));
        fs.insert("w", FsNode::Int(1280));
        fs.insert("rms", FsNode::Real(0.125));
        fs.insert("note", FsNode::Str("say \"hi\" <ok>".into()));
        fs.insert("size", FsNode::Seq(vec![FsNode::Int(3), FsNode::Real(4.5)]));
        fs.insert("sub", FsNode::Map(vec![("x".into(), FsNode::Int(-2))]));
        fs
    }

    #[test]
    fn yaml_round_trip_is_exact() {
        let fs = sample();
        let text = fs.to_yaml_string();
        assert!(text.starts_with("%YAML:1.0\n---\nK: !!opencv-matrix\n   rows: 3\n"), "{text}");
        let back = FileStorage::parse(&text, "s").unwrap();
        assert_eq!(back, fs);
    }

    #[test]
    fn xml_round_trip_is_exact() {
        let fs = sample();
        let text = fs.to_xml_string();
        assert!(text.contains("<K type_id=\"opencv-matrix\">"), "{text}");
        let back = FileStorage::parse(&text, "s").unwrap();
        assert_eq!(back, fs);
    }
}
