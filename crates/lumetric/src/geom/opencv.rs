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

use std::fmt::Write as _;
use std::path::Path;

use super::rig::RigError;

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
            self.data.get(r * self.cols + c).copied()
        } else {
            None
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

/// The top-level entries of an OpenCV FileStorage file, in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FileStorage {
    /// Where it came from (a file name), used in error messages.
    pub source: String,
    /// `name → value`, in file order; names are unique.
    pub entries: Vec<(String, FsNode)>,
}

impl FileStorage {
    /// An empty storage named `source`.
    #[must_use]
    pub fn new(source: impl Into<String>) -> Self {
        Self { source: source.into(), entries: Vec::new() }
    }

    /// The value stored under `key`.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<&FsNode> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    /// Stores `node` under `key`, replacing an existing entry in place.
    pub fn insert(&mut self, key: impl Into<String>, node: FsNode) {
        let key = key.into();
        if let Some(slot) = self.entries.iter_mut().find(|(k, _)| *k == key) {
            slot.1 = node;
        } else {
            self.entries.push((key, node));
        }
    }

    /// The matrix under `key`, which must be `rows`×`cols`.
    pub fn matrix(&self, key: &str, rows: usize, cols: usize) -> Result<&FsMatrix, RigError> {
        match self.get(key) {
            None => Err(RigError::MissingKey { source_name: self.source.clone(), key: key.to_string() }),
            Some(FsNode::Matrix(m)) if m.rows == rows && m.cols == cols => Ok(m),
            Some(other) => Err(RigError::KeyShape {
                source_name: self.source.clone(),
                key: key.to_string(),
                got: match other {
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

    /// Reads a file, YAML or XML by its content.
    pub fn read(path: &Path) -> Result<Self, RigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| RigError::Io { path: path.display().to_string(), source })?;
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        Self::parse(&text, &name)
    }

    /// Parses YAML or XML, chosen by the first non-blank characters.
    pub fn parse(text: &str, source: &str) -> Result<Self, RigError> {
        if looks_like_xml(text) {
            Self::parse_xml(text, source)
        } else {
            Self::parse_yaml(text, source)
        }
    }

    /// Parses the YAML dialect `cv2.FileStorage` writes.
    pub fn parse_yaml(text: &str, source: &str) -> Result<Self, RigError> {
        let lines = logical_lines(text, source)?;
        let mut pos = 0;
        let entries = parse_block_map(&lines, &mut pos, 0, source)?;
        if let Some(l) = lines.get(pos) {
            return Err(parse_err(source, l.number, "unexpected indentation"));
        }
        Ok(Self { source: source.to_string(), entries })
    }

    /// Parses the XML dialect `cv2.FileStorage` writes.
    pub fn parse_xml(text: &str, source: &str) -> Result<Self, RigError> {
        let mut p = XmlParser { text, pos: 0, source };
        p.skip_misc()?;
        let root = p.element()?;
        if root.name != "opencv_storage" {
            return Err(parse_err(
                source,
                p.line_at(0),
                &format!("root element is <{}>, expected <opencv_storage>", root.name),
            ));
        }
        let entries = match xml_to_node(&root, source)? {
            FsNode::Map(m) => m,
            _ => Vec::new(),
        };
        Ok(Self { source: source.to_string(), entries })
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
    let mut open: Option<(Line, i32)> = None;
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
        return Err(parse_err(source, line.number, "unclosed '['"));
    }
    Ok(out)
}

/// Net count of `[` minus `]` outside quotes.
fn bracket_depth(s: &str) -> i32 {
    let mut depth = 0;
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

fn parse_block_map(
    lines: &[Line],
    pos: &mut usize,
    indent: usize,
    source: &str,
) -> Result<Vec<(String, FsNode)>, RigError> {
    let mut entries: Vec<(String, FsNode)> = Vec::new();
    while let Some(line) = lines.get(*pos) {
        if line.indent < indent {
            break;
        }
        if line.indent > indent {
            return Err(parse_err(source, line.number, "unexpected indentation"));
        }
        if line.text.starts_with("- ") || line.text == "-" {
            return Err(parse_err(source, line.number, "block sequences ('- item') are not supported"));
        }
        let (key, rest) =
            split_key(&line.text).ok_or_else(|| parse_err(source, line.number, "expected 'key: value'"))?;
        let number = line.number;
        *pos += 1;
        let (tag, rest) = match rest.strip_prefix("!!") {
            Some(t) => {
                let (tag, r) = t.split_once(char::is_whitespace).unwrap_or((t, ""));
                (Some(tag.to_string()), r.trim().to_string())
            }
            None => (None, rest.to_string()),
        };
        let node = if rest.is_empty() {
            let child_indent = match lines.get(*pos) {
                Some(next) if next.indent > indent => next.indent,
                _ => return Err(parse_err(source, number, &format!("key {key} has no value"))),
            };
            let map = parse_block_map(lines, pos, child_indent, source)?;
            if tag.as_deref() == Some("opencv-matrix") {
                FsNode::Matrix(map_to_matrix(&key, map, source, number)?)
            } else {
                FsNode::Map(map)
            }
        } else {
            parse_flow_value(&rest, source, number)?
        };
        if entries.iter().any(|(k, _)| *k == key) {
            return Err(parse_err(source, number, &format!("duplicate key {key}")));
        }
        entries.push((key, node));
    }
    Ok(entries)
}

/// Splits `key: rest` at the first `: ` (or a trailing `:`), outside quotes.
fn split_key(text: &str) -> Option<(String, String)> {
    let (key, rest) = if let Some(stripped) = text.strip_prefix('"') {
        let end = stripped.find('"')?;
        let after = stripped[end + 1..].trim_start().strip_prefix(':')?;
        (stripped[..end].to_string(), after)
    } else {
        let idx = text.find(": ").or_else(|| text.ends_with(':').then(|| text.len() - 1))?;
        (text[..idx].trim().to_string(), &text[idx + 1..])
    };
    if key.is_empty() {
        return None;
    }
    Some((key, rest.trim().to_string()))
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
    if t.len() >= 2 && t.starts_with('"') && t.ends_with('"') {
        return FsNode::Str(unescape(&t[1..t.len() - 1]));
    }
    if t.len() >= 2 && t.starts_with('\'') && t.ends_with('\'') {
        return FsNode::Str(t[1..t.len() - 1].replace("''", "'"));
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

fn map_to_matrix(key: &str, map: Vec<(String, FsNode)>, source: &str, line: usize) -> Result<FsMatrix, RigError> {
    let field = |name: &str| map.iter().find(|(k, _)| k == name).map(|(_, v)| v);
    let dim = |name: &str| -> Result<usize, RigError> {
        match field(name) {
            Some(FsNode::Int(n)) if *n >= 0 => Ok(*n as usize),
            _ => Err(parse_err(source, line, &format!("matrix {key}: {name} missing or not a count"))),
        }
    };
    let rows = dim("rows")?;
    let cols = dim("cols")?;
    let dt = match field("dt") {
        Some(FsNode::Str(s)) => s.clone(),
        Some(FsNode::Int(i)) => i.to_string(),
        _ => return Err(parse_err(source, line, &format!("matrix {key}: dt missing"))),
    };
    let data = match field("data") {
        Some(node) => node.numbers(),
        None => None,
    }
    .ok_or_else(|| parse_err(source, line, &format!("matrix {key}: data missing or not numbers")))?;
    if data.len() != rows * cols {
        return Err(parse_err(
            source,
            line,
            &format!(
                "matrix {key}: {} data values, {rows}x{cols} needs {} (multi-channel matrices are not supported)",
                data.len(),
                rows * cols
            ),
        ));
    }
    Ok(FsMatrix { rows, cols, dt, data })
}

// ---------------------------------------------------------------- XML reading

struct XmlElement {
    name: String,
    type_id: Option<String>,
    children: Vec<XmlElement>,
    text: String,
    line: usize,
}

struct XmlParser<'a> {
    text: &'a str,
    pos: usize,
    source: &'a str,
}

impl<'a> XmlParser<'a> {
    fn line_at(&self, pos: usize) -> usize {
        self.text[..pos.min(self.text.len())].matches('\n').count() + 1
    }

    fn err(&self, message: &str) -> RigError {
        parse_err(self.source, self.line_at(self.pos), message)
    }

    fn rest(&self) -> &'a str {
        &self.text[self.pos..]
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
                None => return Err(self.err(&format!("unclosed {open}"))),
            }
        }
    }

    fn element(&mut self) -> Result<XmlElement, RigError> {
        let line = self.line_at(self.pos);
        if !self.rest().starts_with('<') {
            return Err(self.err("expected '<'"));
        }
        let end = self.rest().find('>').ok_or_else(|| self.err("unclosed tag"))?;
        let tag = &self.rest()[1..end];
        self.pos += end + 1;
        let (tag, self_closing) = match tag.strip_suffix('/') {
            Some(t) => (t.trim(), true),
            None => (tag.trim(), false),
        };
        let (name, attrs) = tag.split_once(char::is_whitespace).unwrap_or((tag, ""));
        let name = name.to_string();
        let type_id = attribute(attrs, "type_id");
        let mut el = XmlElement { name, type_id, children: Vec::new(), text: String::new(), line };
        if self_closing {
            return Ok(el);
        }
        loop {
            let r = self.rest();
            let lt = r.find('<').ok_or_else(|| self.err(&format!("element <{}> is not closed", el.name)))?;
            el.text.push_str(&r[..lt]);
            self.pos += lt;
            let r = self.rest();
            if r.starts_with("<!--") {
                self.skip_misc()?;
            } else if let Some(after) = r.strip_prefix("</") {
                let close = after.find('>').ok_or_else(|| self.err("unclosed end tag"))?;
                let closing = after[..close].trim();
                if closing != el.name {
                    return Err(self.err(&format!("</{closing}> closes <{}>", el.name)));
                }
                self.pos += 2 + close + 1;
                return Ok(el);
            } else {
                let child = self.element()?;
                el.children.push(child);
            }
        }
    }
}

fn attribute(attrs: &str, name: &str) -> Option<String> {
    let idx = attrs.find(name)?;
    let after = attrs[idx + name.len()..].trim_start().strip_prefix('=')?.trim_start();
    let q = after.chars().next()?;
    if q != '"' && q != '\'' {
        return None;
    }
    let inner = &after[1..];
    let end = inner.find(q)?;
    Some(inner[..end].to_string())
}

fn xml_unescape(s: &str) -> String {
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
    if token.len() >= 2 && token.starts_with('"') && token.ends_with('"') {
        return FsNode::Str(xml_unescape(&token[1..token.len() - 1]));
    }
    parse_scalar(&xml_unescape(token))
}

fn xml_to_node(el: &XmlElement, source: &str) -> Result<FsNode, RigError> {
    if el.children.is_empty() {
        let tokens = xml_tokens(&el.text);
        return Ok(match tokens.len() {
            0 => FsNode::Str(String::new()),
            1 => xml_scalar(&tokens[0]),
            _ => FsNode::Seq(tokens.iter().map(|t| xml_scalar(t)).collect()),
        });
    }
    let mut map = Vec::with_capacity(el.children.len());
    for child in &el.children {
        if map.iter().any(|(k, _): &(String, FsNode)| *k == child.name) {
            return Err(parse_err(source, child.line, &format!("duplicate key {}", child.name)));
        }
        map.push((child.name.clone(), xml_to_node(child, source)?));
    }
    if el.type_id.as_deref() == Some("opencv-matrix") {
        return Ok(FsNode::Matrix(map_to_matrix(&el.name, map, source, el.line)?));
    }
    Ok(FsNode::Map(map))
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

fn write_yaml_entry(out: &mut String, key: &str, node: &FsNode, indent: usize) {
    let pad = " ".repeat(indent);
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
        assert!(e.contains("x.yml") && e.contains("line 7") && e.contains('['), "{e}");
        let bad = "%YAML:1.0\n---\nM1: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [ 1., 2. ]\n";
        let e = FileStorage::parse_yaml(bad, "x.yml").unwrap_err().to_string();
        assert!(e.contains("2x2 needs 4"), "{e}");
        let e = FileStorage::parse_yaml("a:\n  - 1\n", "x.yml").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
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
