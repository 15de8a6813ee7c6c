//! OpenCV `cv::FileStorage` files (YAML, XML and JSON, plain or gzipped), as
//! `cv2.FileStorage` writes them.
//!
//! A small hand parser: `serde_yaml` (and YAML 1.2 parsers in general) reject the
//! `%YAML:1.0` directive OpenCV writes (the colon is not YAML syntax) and know nothing of
//! the `!!opencv-matrix` tags, so the subset OpenCV emits is read here directly:
//!
//! - a header (`%YAML:1.0` or `%YAML 1.2` and `---`, `<?xml ...?>` and `<opencv_storage>`,
//!   or a JSON object `{ ... }`);
//! - YAML: block mappings (`name: value`, nested by indentation), block sequences
//!   (`- item`, of scalars, mappings, sequences or matrices, as OpenCV writes them:
//!   `-` alone with the item below, or `- key: value` inline), flow sequences
//!   `[ 1, [ 2, 3 ] ]` and flow mappings `{ a:1, b: x }` (nested, possibly spanning lines),
//!   numbers, strings;
//! - `!!opencv-matrix` mappings with `rows`, `cols`, `dt` and `data` become [`FsMatrix`];
//!   `dt` may have a channel count (`"3d"`: `data` holds `rows * cols * 3` values, e.g.
//!   `rvecs` as an N x 1 3-channel matrix); `!!opencv-nd-matrix` with `sizes` too;
//! - XML: `<name type_id="opencv-matrix">` (or `opencv-nd-matrix`) elements with `<rows>`,
//!   `<cols>` (or `<sizes>`), `<dt>` and whitespace-separated `<data>`; plain elements
//!   holding scalars, whitespace-separated sequences, child elements (a mapping) or `<_>`
//!   elements (sequence items);
//! - JSON: objects, arrays, numbers and strings; objects with `"type_id": "opencv-matrix"`
//!   are matrices;
//! - `.gz` files (by name or by the gzip magic bytes) are decompressed first, the
//!   decompressed size bounded by [`Limit::TextBytes`].
//!
//! Every node is parsed, including those a reader does not need, so a malformed file is
//! an error with its line wherever the fault is.
//!
//! The readers are iterative and run in time linear in the file: collections nest at most
//! [`Limit::Nesting`] levels (a deeper file is refused with its line), duplicate keys are
//! found through a hash set, and line numbers come from a table of line starts. Files are
//! read through [`read_text`] (size-checked). Errors are one line, `FILE:LINE: reason`.

use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

use super::rig::RigError;
use crate::limits::{self, Limit, TextFileError};

/// A dense matrix entry (`!!opencv-matrix` or `!!opencv-nd-matrix`), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct FsMatrix {
    /// Number of rows (the first size of an n-dimensional matrix).
    pub rows: usize,
    /// Number of columns (the product of the other sizes of an n-dimensional matrix).
    pub cols: usize,
    /// OpenCV element type: an optional channel count and a code (`d` = f64, `f` = f32,
    /// `i` = i32, `u` = u8; `3d` = three f64 channels).
    pub dt: String,
    /// `rows * cols * channels` values, row-major, channels interleaved.
    pub data: Vec<f64>,
    /// The sizes of an `!!opencv-nd-matrix` (empty for an ordinary 2-D matrix).
    pub sizes: Vec<usize>,
}

impl FsMatrix {
    /// A `d` (f64) matrix; `data` must hold `rows * cols` values (checked by the writers'
    /// callers, not here).
    #[must_use]
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Self {
        Self { rows, cols, dt: "d".to_string(), data, sizes: Vec::new() }
    }

    /// The channel count of `dt` (`3d` → 3, `d` → 1); 0 when `dt` is not a valid type.
    #[must_use]
    pub fn channels(&self) -> usize {
        let digits = self.dt.len() - self.dt.trim_start_matches(|c: char| c.is_ascii_digit()).len();
        match self.dt.get(..digits) {
            Some("") => 1,
            Some(d) => d.parse().unwrap_or(0),
            None => 0,
        }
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

    /// True when `data` holds exactly `rows * cols * channels` values.
    #[must_use]
    pub fn is_consistent(&self) -> bool {
        self.rows.checked_mul(self.cols).and_then(|n| n.checked_mul(self.channels())) == Some(self.data.len())
    }

    /// A plain single-channel 2-D matrix (what calibration matrices are).
    #[must_use]
    pub fn is_plain(&self) -> bool {
        self.sizes.is_empty() && self.channels() == 1
    }

    /// `RxC`, `RxC 3-channel` or `AxBxC` (n-dimensional), for messages.
    #[must_use]
    pub fn shape(&self) -> String {
        let dims = if self.sizes.is_empty() {
            format!("{}x{}", self.rows, self.cols)
        } else {
            self.sizes.iter().map(ToString::to_string).collect::<Vec<_>>().join("x")
        };
        match self.channels() {
            1 => dims,
            c => format!("{dims} {c}-channel"),
        }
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
            FsNode::Matrix(m) => format!("a {} matrix", m.shape()),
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
            Some(FsNode::Matrix(m)) if m.rows == rows && m.cols == cols && m.is_plain() && m.is_consistent() => Ok(m),
            Some(other) => Err(RigError::KeyShape {
                source_name: self.source.clone(),
                key: key.to_string(),
                got: match other {
                    FsNode::Matrix(m) if !m.is_consistent() => {
                        format!("a {} matrix with {} values", m.shape(), m.data.len())
                    }
                    FsNode::Matrix(m) => m.shape(),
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

    /// Reads a file, YAML, XML or JSON by its content, gzipped or not (see [`read_text`]);
    /// the size is checked against [`Limit::TextBytes`] first. Errors name the file as given.
    pub fn read(path: &Path) -> Result<Self, RigError> {
        let text = read_text(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses YAML, XML or JSON, chosen by the first non-blank characters (`<`: XML, `{`:
    /// JSON, else YAML). `source` names the text in errors. This is the entry point for
    /// text that is not in a file (and for fuzzing).
    pub fn parse(text: &str, source: &str) -> Result<Self, RigError> {
        let start = text.trim_start_matches('\u{feff}').trim_start();
        if start.starts_with('<') {
            Self::parse_xml(text, source)
        } else if start.starts_with('{') {
            Self::parse_json(text, source)
        } else {
            Self::parse_yaml(text, source)
        }
    }

    /// Parses the JSON dialect `cv2.FileStorage` writes (a top-level object; objects with
    /// `"type_id": "opencv-matrix"` or `"opencv-nd-matrix"` are matrices).
    pub fn parse_json(text: &str, source: &str) -> Result<Self, RigError> {
        limits::check(source, u64::try_from(text.len()).unwrap_or(u64::MAX), Limit::TextBytes)?;
        let lines = LineIndex::new(text);
        let body = text.trim_start_matches('\u{feff}');
        let offset = text.len() - body.len();
        let mut flow = Flow { text: body, pos: 0, offset, source, lines: Lines::Index(&lines), depth: 0, json: true };
        flow.skip_ws();
        if !flow.rest().starts_with('{') {
            return Err(flow.err("expected a JSON object '{ ... }'"));
        }
        let node = flow.value()?;
        flow.skip_ws();
        if !flow.rest().is_empty() {
            return Err(flow.err("text after the closing '}' of the JSON object"));
        }
        let mut node = node;
        match &mut node {
            FsNode::Map(entries) => Ok(Self::from_parsed(source, std::mem::take(entries))),
            other => Err(parse_err(
                source,
                1,
                &format!("the top level is {}, expected an object of named entries", other.kind()),
            )),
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

    /// Writes JSON that `cv2.FileStorage` reads (`"type_id": "opencv-matrix"` objects).
    /// JSON has no NaN or infinity: such reals are written as the strings `.Nan`, `.Inf`.
    #[must_use]
    pub fn to_json_string(&self) -> String {
        let mut out = String::new();
        let map = FsNode::Map(self.entries.clone());
        write_json_node(&mut out, &map, 0);
        out.push('\n');
        out
    }
}

/// Reads a text file as [`limits::read_text`] does; a file whose name ends in `.gz` or
/// that starts with the gzip magic bytes is decompressed first, its decompressed size
/// bounded by [`Limit::TextBytes`] too (so a small file cannot expand without bound).
pub fn read_text(path: &Path) -> Result<String, TextFileError> {
    use std::io::Read;
    let gz_name = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    let magic = {
        let mut head = [0u8; 2];
        std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == [0x1f, 0x8b]
    };
    if !(gz_name || magic) {
        return limits::read_text(path);
    }
    let name = path.display().to_string();
    let read_err = |e: std::io::Error| TextFileError::Read(name.clone(), e.to_string());
    let file = std::fs::File::open(path).map_err(read_err)?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    limits::check(&name, len, Limit::TextBytes)?;
    let max = limits::get().max(Limit::TextBytes);
    let mut bytes = Vec::new();
    flate2::read::MultiGzDecoder::new(file.take(max.saturating_add(1)))
        .take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| TextFileError::Read(name.clone(), format!("not a gzip file or a damaged one: {e}")))?;
    limits::check(&format!("{name} (decompressed)"), u64::try_from(bytes.len()).unwrap_or(u64::MAX), Limit::TextBytes)?;
    String::from_utf8(bytes)
        .map_err(|e| TextFileError::NotUtf8(format!("{name} (decompressed)"), e.utf8_error().valid_up_to()))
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

/// One YAML line after joining flow collections that span lines.
struct Line {
    number: usize,
    indent: usize,
    text: String,
}

/// Drops headers, comments and blanks; joins lines while a `[` or `{` is open.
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
        let opener = match (line.text.find('{'), line.text.find('[')) {
            (Some(brace), Some(bracket)) if brace < bracket => '{',
            (Some(_), None) => '{',
            _ => '[',
        };
        return Err(parse_err(source, line.number, &format!("'{opener}' is not closed before the end of the file")));
    }
    Ok(out)
}

/// Net count of `[` and `{` minus `]` and `}` outside double quotes.
fn bracket_depth(s: &str) -> i64 {
    let mut depth = 0i64;
    let mut quote = false;
    let mut escaped = false;
    for c in s.chars() {
        match c {
            _ if escaped => escaped = false,
            '\\' if quote => escaped = true,
            '"' => quote = !quote,
            '[' | '{' if !quote => depth += 1,
            ']' | '}' if !quote => depth -= 1,
            _ => {}
        }
    }
    depth
}

/// Where a collection being read goes when it closes.
enum Owner {
    /// The top-level mapping.
    Top,
    /// The value of `key` (with its `!!tag`) in the parent mapping.
    Key(String, Option<String>, usize),
    /// An item (with its `!!tag`) of the parent sequence.
    Item(Option<String>, usize),
}

/// The content of a collection being read.
enum Body {
    Map(Vec<(String, FsNode)>, HashSet<String>),
    Seq(Vec<FsNode>),
}

/// A block collection being read: its indentation, its content, and its owner.
struct YamlFrame {
    indent: usize,
    body: Body,
    owner: Owner,
}

impl YamlFrame {
    fn new(indent: usize, seq: bool, owner: Owner) -> Self {
        let body = if seq { Body::Seq(Vec::new()) } else { Body::Map(Vec::new(), HashSet::new()) };
        Self { indent, body, owner }
    }
}

/// A mapping or sequence closed: its node (a matrix when its tag says so).
fn close_body(body: Body, tag: Option<&str>, key: &str, source: &str, line: usize) -> Result<FsNode, RigError> {
    Ok(match body {
        Body::Map(entries, _) => match tag {
            Some("opencv-matrix") => FsNode::Matrix(map_to_matrix(key, entries, false, source, line)?),
            Some("opencv-nd-matrix") => FsNode::Matrix(map_to_matrix(key, entries, true, source, line)?),
            _ => FsNode::Map(entries),
        },
        Body::Seq(items) => FsNode::Seq(items),
    })
}

/// Closes the innermost collection and stores it in its parent.
fn close_yaml_frame(stack: &mut Vec<YamlFrame>, source: &str) -> Result<(), RigError> {
    let Some(frame) = stack.pop() else { return Ok(()) };
    let Some(parent) = stack.last_mut() else { return Ok(()) };
    match (frame.owner, &mut parent.body) {
        (Owner::Key(key, tag, line), Body::Map(entries, seen)) => {
            let node = close_body(frame.body, tag.as_deref(), &key, source, line)?;
            push_unique(entries, seen, key, node, source, line)
        }
        (Owner::Item(tag, line), Body::Seq(items)) => {
            items.push(close_body(frame.body, tag.as_deref(), "(sequence item)", source, line)?);
            Ok(())
        }
        _ => Ok(()),
    }
}

/// `- item` (or `-` alone).
fn is_dash(text: &str) -> bool {
    text == "-" || text.starts_with("- ")
}

/// `!!tag rest` → (`Some(tag)`, `rest`).
fn split_tag(text: &str) -> (Option<String>, &str) {
    match text.strip_prefix("!!") {
        Some(t) => {
            let (tag, r) = t.split_once(char::is_whitespace).unwrap_or((t, ""));
            (Some(tag.to_string()), r.trim())
        }
        None => (None, text),
    }
}

/// The top-level mapping of the logical lines, read with an explicit stack of open collections.
fn parse_yaml_lines(lines: &[Line], source: &str) -> Result<Vec<(String, FsNode)>, RigError> {
    let mut stack = vec![YamlFrame::new(0, false, Owner::Top)];
    for (i, line) in lines.iter().enumerate() {
        let next = lines.get(i + 1);
        // A collection ends at a line less indented than it; a sequence also at a line of
        // its own indentation that is not an item (`key:` followed by `- a` at the key's
        // indentation, then `other: 1`).
        while stack.len() > 1
            && stack.last().is_some_and(|f| {
                line.indent < f.indent
                    || (line.indent == f.indent && matches!(f.body, Body::Seq(_)) && !is_dash(&line.text))
            })
        {
            close_yaml_frame(&mut stack, source)?;
        }
        let mut indent = line.indent;
        let mut text: &str = &line.text;
        // `- a: 1` and `- - 1` open a collection inside the item on the same line: the loop
        // reads the rest of the line again as the first line of that collection.
        loop {
            let depth = stack.len() + 1;
            let Some(top) = stack.last_mut() else { break };
            if indent != top.indent {
                return Err(parse_err(source, line.number, "unexpected indentation"));
            }
            let child = |tag: Option<String>, key: Option<String>, what: &str| -> Result<YamlFrame, RigError> {
                let owner = match key {
                    Some(k) => Owner::Key(k, tag, line.number),
                    None => Owner::Item(tag, line.number),
                };
                check_depth(source, line.number, what, depth)?;
                match next {
                    Some(n) if n.indent > indent => Ok(YamlFrame::new(n.indent, is_dash(&n.text), owner)),
                    Some(n) if n.indent == indent && is_dash(&n.text) && matches!(owner, Owner::Key(..)) => {
                        Ok(YamlFrame::new(n.indent, true, owner))
                    }
                    _ => Err(parse_err(source, line.number, &format!("{what} has no value"))),
                }
            };
            if is_dash(text) {
                let Body::Seq(items) = &mut top.body else {
                    return Err(parse_err(source, line.number, "a '- item' where 'key: value' was expected"));
                };
                let after = &text[1..];
                let rest = after.trim_start();
                let col = indent + 1 + (after.len() - rest.len());
                let (tag, rest) = split_tag(rest);
                if rest.is_empty() {
                    let frame = child(tag, None, "sequence item '-'")?;
                    stack.push(frame);
                    break;
                }
                if is_dash(rest) || (!rest.starts_with(['[', '{']) && split_key(rest).is_some()) {
                    check_depth(source, line.number, "sequence item", depth)?;
                    stack.push(YamlFrame::new(col, is_dash(rest), Owner::Item(tag, line.number)));
                    indent = col;
                    text = rest;
                    continue;
                }
                items.push(parse_flow_value(rest, source, line.number, depth)?);
                break;
            }
            let Body::Map(entries, seen) = &mut top.body else {
                return Err(parse_err(source, line.number, "'key: value' where a '- item' was expected"));
            };
            let (key, rest) = split_key(text).ok_or_else(|| parse_err(source, line.number, "expected 'key: value'"))?;
            let (tag, rest) = split_tag(rest);
            if rest.is_empty() {
                let what = format!("key {}", short(&key));
                let frame = child(tag, Some(key), &what)?;
                stack.push(frame);
            } else {
                let node = parse_flow_value(rest, source, line.number, depth)?;
                push_unique(entries, seen, key, node, source, line.number)?;
            }
            break;
        }
    }
    while stack.len() > 1 {
        close_yaml_frame(&mut stack, source)?;
    }
    match stack.pop().map(|f| f.body) {
        Some(Body::Map(entries, _)) => Ok(entries),
        _ => Ok(Vec::new()),
    }
}

/// A FileStorage name: a letter or `_` first, then letters, digits, `_`, `-`, `.` (and
/// spaces when quoted). Anything else is not a key, so every key read can be written back.
fn valid_key(key: &str, quoted: bool) -> bool {
    key.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && key.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') || (quoted && c == ' '))
}

/// Splits `key: rest` at the first `: ` (or a trailing `:`), outside quotes.
fn split_key(text: &str) -> Option<(String, &str)> {
    let (key, rest) = if let Some(stripped) = text.strip_prefix('"') {
        let end = stripped.find('"')?;
        let after = stripped.get(end + 1..)?.trim_start().strip_prefix(':')?;
        if !(after.is_empty() || after.starts_with(' ')) {
            return None;
        }
        (stripped.get(..end)?.to_string(), after)
    } else {
        let idx = text.find(": ").or_else(|| text.ends_with(':').then(|| text.len() - 1))?;
        (text.get(..idx)?.trim().to_string(), text.get(idx + 1..)?)
    };
    if !valid_key(&key, text.starts_with('"')) {
        return None;
    }
    Some((key, rest.trim()))
}

/// A value on one logical line: a scalar, or a flow collection (`depth` levels down).
fn parse_flow_value(text: &str, source: &str, line: usize, depth: usize) -> Result<FsNode, RigError> {
    let t = text.trim();
    if t.starts_with("!!") {
        return Err(parse_err(source, line, &format!("tag {} before a value on the same line", short(t))));
    }
    if !t.starts_with(['[', '{']) {
        return Ok(parse_scalar(t));
    }
    let mut flow = Flow { text: t, pos: 0, offset: 0, source, lines: Lines::Fixed(line), depth, json: false };
    let node = flow.value()?;
    flow.skip_ws();
    if !flow.rest().is_empty() {
        return Err(flow.err(&format!("text after the closing bracket: {}", short(flow.rest()))));
    }
    Ok(node)
}

/// How a flow reader turns a position into a line.
enum Lines<'a> {
    /// Every position is on this line (a YAML logical line).
    Fixed(usize),
    /// Positions (plus the reader's offset) are looked up (a JSON file).
    Index(&'a LineIndex),
}

/// An open flow collection: a sequence, or a mapping with its pending key.
enum FlowFrame {
    Seq(Vec<FsNode>),
    Map(Vec<(String, FsNode)>, HashSet<String>, Option<String>, usize),
}

/// Reads flow collections (`[ ... ]`, `{ ... }`) of YAML and the whole of a JSON file,
/// iteratively, with an explicit stack.
struct Flow<'a> {
    text: &'a str,
    pos: usize,
    offset: usize,
    source: &'a str,
    lines: Lines<'a>,
    /// Nesting levels outside this text (the YAML block collections around it).
    depth: usize,
    /// JSON: objects with a `type_id` are matrices; keys are quoted.
    json: bool,
}

impl<'a> Flow<'a> {
    fn rest(&self) -> &'a str {
        self.text.get(self.pos..).unwrap_or("")
    }

    fn line_at(&self, pos: usize) -> usize {
        match self.lines {
            Lines::Fixed(l) => l,
            Lines::Index(ix) => ix.line(pos + self.offset),
        }
    }

    fn err(&self, message: &str) -> RigError {
        parse_err(self.source, self.line_at(self.pos), message)
    }

    fn skip_ws(&mut self) {
        let r = self.rest();
        self.pos += r.len() - r.trim_start().len();
    }

    /// A quoted string at `pos` (which holds the quote), unescaped.
    fn quoted(&mut self) -> Result<String, RigError> {
        let r = self.rest();
        let Some(q) = r.chars().next() else { return Err(self.err("expected a string")) };
        let mut out = String::new();
        let mut chars = r.char_indices().skip(1);
        while let Some((i, c)) = chars.next() {
            if c == q {
                if q == '\'' && r[i + 1..].starts_with('\'') {
                    out.push('\'');
                    chars.next();
                    continue;
                }
                self.pos += i + 1;
                return Ok(out);
            }
            if c == '\\' && q == '"' {
                match chars.next().map(|(_, e)| e) {
                    Some('n') => out.push('\n'),
                    Some('t') => out.push('\t'),
                    Some('r') => out.push('\r'),
                    Some('b') => out.push('\u{8}'),
                    Some('f') => out.push('\u{c}'),
                    Some('u') => {
                        let hex: String = (0..4).filter_map(|_| chars.next().map(|(_, h)| h)).collect();
                        let code = u32::from_str_radix(&hex, 16).ok().and_then(char::from_u32);
                        out.push(code.unwrap_or('\u{fffd}'));
                    }
                    Some(other) => out.push(other),
                    None => break,
                }
            } else {
                out.push(c);
            }
        }
        Err(self.err("string is not closed"))
    }

    /// A plain token up to one of `stops` (or the end).
    fn plain(&mut self, stops: &[char]) -> &'a str {
        let r = self.rest();
        let end = r.find(stops).unwrap_or(r.len());
        self.pos += end;
        r[..end].trim()
    }

    /// One value: a scalar or a whole (nested) collection.
    fn value(&mut self) -> Result<FsNode, RigError> {
        let mut stack: Vec<FlowFrame> = Vec::new();
        loop {
            self.skip_ws();
            let line = self.line_at(self.pos);
            // Inside a mapping with no pending key: a key, or the end of the mapping.
            if let Some(FlowFrame::Map(_, _, pending @ None, _)) = stack.last_mut() {
                let r = self.text.get(self.pos..).unwrap_or("");
                if r.starts_with(',') {
                    self.pos += 1;
                    continue;
                }
                if !r.starts_with('}') {
                    let quoted = r.starts_with(['"', '\'']);
                    let key = if quoted {
                        let k = self.quoted()?;
                        self.skip_ws();
                        k
                    } else {
                        self.plain(&[':', ',', '}', ']']).to_string()
                    };
                    if !self.rest().starts_with(':') {
                        return Err(self.err(&format!("flow mapping key {} has no ':'", short(&key))));
                    }
                    self.pos += 1;
                    if !valid_key(&key, quoted) {
                        return Err(parse_err(
                            self.source,
                            line,
                            &format!("{} is not a key (a letter or '_' first)", short(&key)),
                        ));
                    }
                    if let Some(FlowFrame::Map(_, _, pending, _)) = stack.last_mut() {
                        *pending = Some(key);
                    }
                    continue;
                }
                let _ = pending;
            }
            let r = self.rest();
            let node = if r.starts_with('[') || r.starts_with('{') {
                self.pos += 1;
                let depth = self.depth + stack.len() + 1;
                check_depth(self.source, line, "flow collection", depth)?;
                stack.push(if r.starts_with('[') {
                    FlowFrame::Seq(Vec::new())
                } else {
                    FlowFrame::Map(Vec::new(), HashSet::new(), None, line)
                });
                continue;
            } else if r.starts_with(']') || r.starts_with('}') {
                let close = if r.starts_with(']') { ']' } else { '}' };
                self.pos += 1;
                match stack.pop() {
                    Some(FlowFrame::Seq(items)) if close == ']' => FsNode::Seq(items),
                    Some(FlowFrame::Map(entries, _, None, open_line)) if close == '}' => {
                        self.finish_map(entries, open_line)?
                    }
                    Some(FlowFrame::Map(_, _, Some(k), _)) => {
                        return Err(parse_err(
                            self.source,
                            line,
                            &format!("flow mapping key {} has no value", short(&k)),
                        ))
                    }
                    _ => {
                        return Err(parse_err(self.source, line, &format!("'{close}' does not close an open bracket")))
                    }
                }
            } else if r.starts_with(',') {
                self.pos += 1;
                if matches!(stack.last(), Some(FlowFrame::Seq(..))) {
                    continue;
                }
                return Err(self.err("',' outside a collection"));
            } else if r.is_empty() {
                return Err(self.err("a collection is not closed"));
            } else if r.starts_with("!!") {
                return Err(self.err("tags inside flow collections are not supported"));
            } else if r.starts_with(['"', '\'']) {
                FsNode::Str(self.quoted()?)
            } else {
                let stops: &[char] = if stack.is_empty() { &[] } else { &[',', ']', '}'] };
                let token = self.plain(stops);
                if self.json {
                    match token {
                        "true" => FsNode::Int(1),
                        "false" => FsNode::Int(0),
                        "null" => FsNode::Str(String::new()),
                        t => match parse_scalar(t) {
                            FsNode::Str(_) => {
                                return Err(parse_err(self.source, line, &format!("{} is not a JSON value", short(t))))
                            }
                            n => n,
                        },
                    }
                } else {
                    parse_scalar(token)
                }
            };
            match stack.last_mut() {
                None => return Ok(node),
                Some(FlowFrame::Seq(items)) => items.push(node),
                Some(FlowFrame::Map(entries, seen, pending, _)) => {
                    if let Some(key) = pending.take() {
                        push_unique(entries, seen, key, node, self.source, line)?;
                    }
                }
            }
        }
    }

    /// A closed mapping: a matrix when it is a JSON object with a `type_id`.
    fn finish_map(&self, mut entries: Vec<(String, FsNode)>, line: usize) -> Result<FsNode, RigError> {
        if self.json {
            if let Some(i) = entries.iter().position(|(k, _)| k == "type_id") {
                let kind = match entries.get(i).map(|(_, v)| v) {
                    Some(FsNode::Str(s)) => s.clone(),
                    _ => String::new(),
                };
                if kind == "opencv-matrix" || kind == "opencv-nd-matrix" {
                    entries.remove(i);
                    return Ok(FsNode::Matrix(map_to_matrix(
                        "(object)",
                        entries,
                        kind == "opencv-nd-matrix",
                        self.source,
                        line,
                    )?));
                }
            }
        }
        Ok(FsNode::Map(entries))
    }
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
                Some('r') => out.push('\r'),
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

/// OpenCV's largest channel count (`CV_CN_MAX`) and dimension count (`CV_MAX_DIM`).
const MAX_CHANNELS: usize = 512;
const MAX_DIMS: usize = 32;

fn map_to_matrix(
    key: &str,
    map: Vec<(String, FsNode)>,
    nd: bool,
    source: &str,
    line: usize,
) -> Result<FsMatrix, RigError> {
    let key = short(key);
    let err = |message: String| parse_err(source, line, &format!("matrix {key}: {message}"));
    let field = |name: &str| map.iter().find(|(k, _)| k == name).map(|(_, v)| v);
    let count = |name: &str, node: Option<&FsNode>| -> Result<usize, RigError> {
        match node {
            Some(FsNode::Int(n)) if *n >= 0 => usize::try_from(*n).map_err(|_| err(format!("{name} {n} is too large"))),
            Some(FsNode::Int(n)) => Err(err(format!("{name} must be a count (0 or more), got {n}"))),
            Some(other) => Err(err(format!("{name} must be a whole number, got {}", other.kind()))),
            None => Err(err(format!("{name} is missing"))),
        }
    };
    let sizes = if nd {
        let items = match field("sizes") {
            Some(FsNode::Seq(items)) => items.iter().collect::<Vec<_>>(),
            Some(one @ FsNode::Int(_)) => vec![one],
            Some(other) => return Err(err(format!("sizes must be a sequence of counts, got {}", other.kind()))),
            None => return Err(err("sizes is missing".to_string())),
        };
        if items.is_empty() || items.len() > MAX_DIMS {
            return Err(err(format!("sizes has {} dimensions, expected 1 to {MAX_DIMS}", items.len())));
        }
        items.into_iter().map(|n| count("sizes", Some(n))).collect::<Result<Vec<_>, _>>()?
    } else {
        Vec::new()
    };
    let (rows, cols) = if nd {
        let rest = sizes.get(1..).unwrap_or(&[]).iter().try_fold(1usize, |a, &b| a.checked_mul(b));
        let cols = rest.ok_or_else(|| err("sizes multiply to more than 2^64".to_string()))?;
        (sizes.first().copied().unwrap_or(1), cols)
    } else {
        (count("rows", field("rows"))?, count("cols", field("cols"))?)
    };
    let dt = match field("dt") {
        Some(FsNode::Str(s)) => s.clone(),
        Some(FsNode::Int(i)) => i.to_string(),
        Some(other) => return Err(err(format!("dt must be a type code such as d, got {}", other.kind()))),
        None => return Err(err("dt is missing".to_string())),
    };
    // `dt` is `[channels]type`, e.g. `d` or `3f`.
    let digits = dt.len() - dt.trim_start_matches(|c: char| c.is_ascii_digit()).len();
    let (channel_text, code) = dt.split_at(digits);
    let mut code_chars = code.chars();
    let bad_dt = || err(format!("dt {} is not an OpenCV type ([channels] u, c, w, s, i, f, h, d)", short(&dt)));
    let (Some(code), None) = (code_chars.next(), code_chars.next()) else { return Err(bad_dt()) };
    let Some((type_name, range)) = dt_range(code) else { return Err(bad_dt()) };
    let channels = if channel_text.is_empty() { Ok(1) } else { channel_text.parse::<usize>() };
    let channels = match channels {
        Ok(c) if (1..=MAX_CHANNELS).contains(&c) => c,
        _ => {
            return Err(err(format!(
                "dt {} has {} channels, expected 1 to {MAX_CHANNELS}",
                short(&dt),
                short(channel_text)
            )))
        }
    };
    let data = match field("data") {
        Some(node) => node.numbers(),
        None => return Err(err("data is missing".to_string())),
    }
    .ok_or_else(|| err("data must be numbers".to_string()))?;
    let need = rows.checked_mul(cols).and_then(|n| n.checked_mul(channels));
    if need != Some(data.len()) {
        let need = need.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string());
        let shape = if channels == 1 { format!("{rows}x{cols}") } else { format!("{rows}x{cols}x{channels} channels") };
        return Err(err(format!("{} data values, {shape} needs {need}", data.len())));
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
    Ok(FsMatrix { rows, cols, dt, data, sizes })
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

/// The name OpenCV gives the items of a sequence in XML.
const XML_ITEM: &str = "_";

/// An element being read: its name, `type_id`, line, text and child entries (items of a
/// sequence are named `_`; text between them is held as `_` items too, in order).
struct XmlFrame {
    name: String,
    type_id: Option<String>,
    line: usize,
    text: String,
    children: Vec<(String, FsNode)>,
    seen: HashSet<String>,
}

impl XmlFrame {
    /// Moves the text read so far into `_` items (a sequence's scalars before an element).
    fn flush_text(&mut self) {
        for t in xml_tokens(&std::mem::take(&mut self.text)) {
            self.children.push((XML_ITEM.to_string(), xml_scalar(&t)));
        }
    }

    /// Adds a child element; names must be unique, but for sequence items.
    fn push(&mut self, name: String, node: FsNode, source: &str, line: usize) -> Result<(), RigError> {
        self.flush_text();
        if name == XML_ITEM {
            self.children.push((name, node));
            Ok(())
        } else {
            push_unique(&mut self.children, &mut self.seen, name, node, source, line)
        }
    }

    /// The value of the closed element.
    fn finish(mut self, source: &str) -> Result<FsNode, RigError> {
        if let Some(kind @ ("opencv-matrix" | "opencv-nd-matrix")) = self.type_id.as_deref() {
            let nd = kind == "opencv-nd-matrix";
            return Ok(FsNode::Matrix(map_to_matrix(&self.name, self.children, nd, source, self.line)?));
        }
        if !self.children.is_empty() {
            if !xml_tokens(&self.text).is_empty() || self.children.iter().any(|(k, _)| k == XML_ITEM) {
                self.flush_text();
                if self.children.iter().any(|(k, _)| k != XML_ITEM) {
                    return Err(parse_err(
                        source,
                        self.line,
                        &format!(
                            "element <{}> mixes named elements with sequence items (text or <_>)",
                            short(&self.name)
                        ),
                    ));
                }
                return Ok(FsNode::Seq(std::mem::take(&mut self.children).into_iter().map(|(_, v)| v).collect()));
            }
            return Ok(FsNode::Map(std::mem::take(&mut self.children)));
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
    type_id: Option<String>,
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
        let type_id = attribute(attrs, "type_id");
        Ok(Tag { name: name.to_string(), type_id, self_closing, line: self.lines.line(start) })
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
            type_id: tag.type_id,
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
                    if top.children.iter().any(|(k, _)| k == XML_ITEM) || !xml_tokens(&top.text).is_empty() {
                        return Err(parse_err(
                            self.source,
                            top.line,
                            "<opencv_storage> holds sequence items; expected named elements",
                        ));
                    }
                    return self.end_of_document(top.children);
                };
                let (name, line) = (top.name.clone(), top.line);
                let node = top.finish(self.source)?;
                parent.push(name, node, self.source, line)?;
            } else {
                let tag = self.open_tag()?;
                if tag.self_closing {
                    let Some(parent) = stack.last_mut() else { return Err(self.err("element outside the root")) };
                    let node = match tag.type_id.as_deref() {
                        Some(kind @ ("opencv-matrix" | "opencv-nd-matrix")) => FsNode::Matrix(map_to_matrix(
                            &tag.name,
                            Vec::new(),
                            kind == "opencv-nd-matrix",
                            self.source,
                            tag.line,
                        )?),
                        _ => FsNode::Str(String::new()),
                    };
                    parent.push(tag.name, node, self.source, tag.line)?;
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
        FsNode::Str(s) => {
            format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n").replace('\r', "\\r"))
        }
        _ => String::new(),
    }
}

fn is_scalar(node: &FsNode) -> bool {
    matches!(node, FsNode::Int(_) | FsNode::Real(_) | FsNode::Str(_))
}

/// A key as YAML writes it: plain when it is an OpenCV-style name, else quoted (so it reads back).
fn yaml_key(key: &str) -> std::borrow::Cow<'_, str> {
    if valid_key(key, false) {
        key.into()
    } else {
        format!("\"{key}\"").into()
    }
}

/// `dt` as OpenCV writes it: quoted when it starts with a channel count.
fn yaml_dt(dt: &str) -> String {
    if dt.starts_with(|c: char| c.is_ascii_digit()) {
        format!("\"{dt}\"")
    } else {
        dt.to_string()
    }
}

fn write_yaml_entry(out: &mut String, key: &str, node: &FsNode, indent: usize) {
    let head = format!("{}{}:", " ".repeat(indent), yaml_key(key));
    write_yaml_node(out, &head, node, indent);
}

/// Writes `head` (`key:` or `-`, already indented by `indent`) and the value.
fn write_yaml_node(out: &mut String, head: &str, node: &FsNode, indent: usize) {
    let inner = " ".repeat(indent + 3);
    match node {
        FsNode::Matrix(m) => {
            if m.sizes.is_empty() {
                let _ = writeln!(out, "{head} !!opencv-matrix");
                let _ = writeln!(out, "{inner}rows: {}", m.rows);
                let _ = writeln!(out, "{inner}cols: {}", m.cols);
            } else {
                let sizes: Vec<String> = m.sizes.iter().map(ToString::to_string).collect();
                let _ = writeln!(out, "{head} !!opencv-nd-matrix");
                let _ = writeln!(out, "{inner}sizes: [ {} ]", sizes.join(", "));
            }
            let _ = writeln!(out, "{inner}dt: {}", yaml_dt(&m.dt));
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
        FsNode::Seq(items) if items.is_empty() => {
            let _ = writeln!(out, "{head} []");
        }
        FsNode::Seq(items) if items.iter().all(is_scalar) => {
            let values: Vec<String> = items.iter().map(fmt_scalar_yaml).collect();
            let _ = writeln!(out, "{head} [ {} ]", values.join(", "));
        }
        FsNode::Seq(items) => {
            let _ = writeln!(out, "{head}");
            for item in items {
                write_yaml_node(out, &format!("{inner}-"), item, indent + 3);
            }
        }
        FsNode::Map(entries) if entries.is_empty() => {
            let _ = writeln!(out, "{head} {{}}");
        }
        FsNode::Map(entries) => {
            let _ = writeln!(out, "{head}");
            for (k, v) in entries {
                write_yaml_entry(out, k, v, indent + 3);
            }
        }
        scalar => {
            let _ = writeln!(out, "{head} {}", fmt_scalar_yaml(scalar));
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
    let inner = " ".repeat(indent + 2);
    match node {
        FsNode::Matrix(m) => {
            let dt =
                if m.dt.starts_with(|c: char| c.is_ascii_digit()) { format!("\"{}\"", m.dt) } else { m.dt.clone() };
            if m.sizes.is_empty() {
                let _ = writeln!(out, "{pad}<{key} type_id=\"opencv-matrix\">");
                let _ = writeln!(out, "{inner}<rows>{}</rows>", m.rows);
                let _ = writeln!(out, "{inner}<cols>{}</cols>", m.cols);
            } else {
                let sizes: Vec<String> = m.sizes.iter().map(ToString::to_string).collect();
                let _ = writeln!(out, "{pad}<{key} type_id=\"opencv-nd-matrix\">");
                let _ = writeln!(out, "{inner}<sizes>{}</sizes>", sizes.join(" "));
            }
            let _ = writeln!(out, "{inner}<dt>{dt}</dt>");
            let _ = write!(out, "{inner}<data>");
            for chunk in m.data.chunks(4) {
                let values: Vec<String> = chunk.iter().map(|&v| fmt_real(v)).collect();
                let _ = write!(out, "\n{inner}  {}", values.join(" "));
            }
            let _ = writeln!(out, "</data></{key}>");
        }
        FsNode::Seq(items) if items.iter().all(is_scalar) => {
            let values: Vec<String> = items.iter().map(fmt_scalar_xml).collect();
            let _ = writeln!(out, "{pad}<{key}>{}</{key}>", values.join(" "));
        }
        FsNode::Seq(items) => {
            let _ = writeln!(out, "{pad}<{key}>");
            for item in items {
                if is_scalar(item) {
                    let _ = writeln!(out, "{inner}{}", fmt_scalar_xml(item));
                } else {
                    write_xml_entry(out, XML_ITEM, item, indent + 2);
                }
            }
            let _ = writeln!(out, "{pad}</{key}>");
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

/// A JSON string literal.
fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn fmt_scalar_json(node: &FsNode) -> String {
    match node {
        FsNode::Int(i) => i.to_string(),
        // JSON has no NaN or infinity: OpenCV's YAML spellings, as strings.
        FsNode::Real(r) if !r.is_finite() => json_string(&fmt_real(*r)),
        FsNode::Real(r) => fmt_real(*r),
        FsNode::Str(s) => json_string(s),
        _ => String::new(),
    }
}

/// Writes a JSON value at `indent` (the opening already placed by the caller).
fn write_json_node(out: &mut String, node: &FsNode, indent: usize) {
    let inner = " ".repeat(indent + 4);
    let pad = " ".repeat(indent);
    let entries_of = |m: &FsMatrix| -> Vec<(String, String)> {
        let mut e = vec![(
            "type_id".to_string(),
            json_string(if m.sizes.is_empty() { "opencv-matrix" } else { "opencv-nd-matrix" }),
        )];
        if m.sizes.is_empty() {
            e.push(("rows".into(), m.rows.to_string()));
            e.push(("cols".into(), m.cols.to_string()));
        } else {
            let s: Vec<String> = m.sizes.iter().map(ToString::to_string).collect();
            e.push(("sizes".into(), format!("[ {} ]", s.join(", "))));
        }
        e.push(("dt".into(), json_string(&m.dt)));
        let d: Vec<String> = m.data.iter().map(|&v| fmt_scalar_json(&FsNode::Real(v))).collect();
        e.push(("data".into(), format!("[ {} ]", d.join(", "))));
        e
    };
    match node {
        FsNode::Matrix(m) => {
            let body: Vec<String> =
                entries_of(m).into_iter().map(|(k, v)| format!("{inner}{}: {v}", json_string(&k))).collect();
            let _ = write!(out, "{{\n{}\n{pad}}}", body.join(",\n"));
        }
        FsNode::Seq(items) if items.is_empty() => out.push_str("[]"),
        FsNode::Seq(items) => {
            out.push_str("[\n");
            for (i, item) in items.iter().enumerate() {
                out.push_str(&inner);
                write_json_node(out, item, indent + 4);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{pad}]");
        }
        FsNode::Map(entries) if entries.is_empty() => out.push_str("{}"),
        FsNode::Map(entries) => {
            out.push_str("{\n");
            for (i, (k, v)) in entries.iter().enumerate() {
                let _ = write!(out, "{inner}{}: ", json_string(k));
                write_json_node(out, v, indent + 4);
                out.push_str(if i + 1 < entries.len() { ",\n" } else { "\n" });
            }
            let _ = write!(out, "{pad}}}");
        }
        scalar => out.push_str(&fmt_scalar_json(scalar)),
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
        assert_eq!(
            nested[1].1,
            FsNode::Matrix(FsMatrix { rows: 1, cols: 2, dt: "f".into(), data: vec![0.5, -2.0], sizes: Vec::new() })
        );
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
        let e = FileStorage::parse_yaml("a:\n  - 1\n  b: 2\n", "x.yml").unwrap_err().to_string();
        assert_eq!(e, "x.yml:3: unexpected indentation");
        let e = FileStorage::parse_yaml("a:\n  - 1\n  - b: 2\n  c: 3\n", "x.yml").unwrap_err().to_string();
        assert_eq!(e, "x.yml:4: unexpected indentation");
        let e = FileStorage::parse_yaml("a:\n  b: 1\n  - 2\n", "x.yml").unwrap_err().to_string();
        assert_eq!(e, "x.yml:3: a '- item' where 'key: value' was expected");
    }

    #[test]
    fn block_and_flow_collections_nest() {
        let text = "%YAML 1.2\n---\nseq:\n   - 1\n   - [ 2, { a:1, b: two words }, [] ]\n   -\n      k: v\n      m: !!opencv-matrix\n         rows: 1\n         cols: 1\n         dt: \"3d\"\n         data: [ 1., 2., 3. ]\n   - x: 1\n     y: [ 1,\n        2 ]\n   - - 5\n     - 6\ncompact:\n- a\n- b\nafter: {}\n";
        let fs = FileStorage::parse(text, "c.yml").unwrap();
        let FsNode::Seq(items) = fs.get("seq").unwrap() else { panic!("seq") };
        assert_eq!(items.len(), 5);
        assert_eq!(items[0], FsNode::Int(1));
        let FsNode::Seq(flow) = &items[1] else { panic!("flow seq") };
        assert_eq!(
            flow[1],
            FsNode::Map(vec![("a".into(), FsNode::Int(1)), ("b".into(), FsNode::Str("two words".into()))])
        );
        assert_eq!(flow[2], FsNode::Seq(vec![]));
        let FsNode::Map(m) = &items[2] else { panic!("map item") };
        let FsNode::Matrix(mat) = &m[1].1 else { panic!("matrix") };
        assert_eq!((mat.channels(), mat.data.len()), (3, 3));
        assert_eq!(
            items[3],
            FsNode::Map(vec![
                ("x".into(), FsNode::Int(1)),
                ("y".into(), FsNode::Seq(vec![FsNode::Int(1), FsNode::Int(2)]))
            ])
        );
        assert_eq!(items[4], FsNode::Seq(vec![FsNode::Int(5), FsNode::Int(6)]));
        assert_eq!(fs.get("compact"), Some(&FsNode::Seq(vec![FsNode::Str("a".into()), FsNode::Str("b".into())])));
        assert_eq!(fs.get("after"), Some(&FsNode::Map(vec![])));
        // Written and read again, in the three formats.
        for text in [fs.to_yaml_string(), fs.to_json_string()] {
            assert_eq!(FileStorage::parse(&text, "c").unwrap().entries(), fs.entries(), "{text}");
        }
    }

    #[test]
    fn faults_in_nodes_no_reader_needs_are_errors_with_their_line() {
        let cases: [(&str, &str); 8] = [
            ("a: 1\nunused:\n   - [ 1, 2\n", "x.yml:3: '[' is not closed before the end of the file"),
            ("a: 1\nunused:\n   - { k 1 }\n", "x.yml:3: flow mapping key k 1 has no ':'"),
            ("a: 1\nunused:\n   - { a: 1, a: 2 }\n", "x.yml:3: duplicate key a"),
            ("a: 1\nunused: [ 1 ] ]\n", "x.yml:2: text after the closing bracket: ]"),
            ("a: 1\nunused:\n   -\n", "x.yml:3: sequence item '-' has no value"),
            (
                "a: 1\nv:\n   - !!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: \"2d\"\n      data: [ 1. ]\n",
                "x.yml:3: matrix (sequence item): 1 data values, 1x1x2 channels needs 2",
            ),
            ("{\n  \"a\": 1,\n  \"b\": [ 1, nope ]\n}\n", "x.yml:3: nope is not a JSON value"),
            (
                "{\n \"K\": {\n  \"type_id\": \"opencv-matrix\", \"rows\": 2, \"cols\": 1, \"dt\": \"d\",\n  \"data\": [ 1.0 ] } }\n",
                "x.yml:2: matrix (object): 1 data values, 2x1 needs 2",
            ),
        ];
        for (text, want) in cases {
            let e = FileStorage::parse(text, "x.yml").unwrap_err().to_string();
            assert_eq!(e, want, "{text}");
        }
        let xml =
            "<?xml version=\"1.0\"?>\n<opencv_storage>\n<s>1 2\n<_><a>1</a></_>\n<b>3</b></s>\n</opencv_storage>\n";
        let e = FileStorage::parse(xml, "x.xml").unwrap_err().to_string();
        assert_eq!(e, "x.xml:3: element <s> mixes named elements with sequence items (text or <_>)");
    }

    #[test]
    fn gzipped_files_are_bounded_after_decompression() {
        use std::io::Write as _;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.yml.gz");
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        gz.write_all(YAML.as_bytes()).unwrap();
        std::fs::write(&path, gz.finish().unwrap()).unwrap();
        assert_eq!(FileStorage::read(&path).unwrap().get("flags"), Some(&FsNode::Int(14)));
        // Not gzip though named so: refused with the file's name.
        let bad = dir.path().join("bad.yml.gz");
        std::fs::write(&bad, "%YAML:1.0\na: 1\n").unwrap();
        let e = FileStorage::read(&bad).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: cannot read: not a gzip file", bad.display())), "{e}");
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
