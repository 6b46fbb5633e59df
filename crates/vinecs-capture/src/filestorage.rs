//! The subset of OpenCV `FileStorage` YAML that camera files use (EasyMocap's
//! `intri.yml` / `extri.yml`, OpenCV's calibration samples):
//!
//! ```yaml
//! %YAML:1.0
//! ---
//! names:
//!    - "1"
//!    - "2"
//! K_1: !!opencv-matrix
//!    rows: 3
//!    cols: 3
//!    dt: d
//!    data: [ 1.1e+03, 0., 5.1e+02, 0.,
//!        1.1e+03, 5.1e+02, 0., 0., 1. ]
//! H_1: 1024
//! ```
//!
//! Block mappings and sequences nested by indentation, scalars (plain or quoted), flow
//! sequences of scalars (`[a, b]`, which may continue over lines) and `!!opencv-matrix`
//! mappings (`rows`, `cols`, `dt`, `data`). Anchors, flow mappings, multi-document
//! files and block scalars are refused with the line at fault; nothing else of YAML is
//! needed for these files.

#[cfg(any(test, feature = "test-support"))]
use std::fmt::Write as _;
use std::path::Path;
use vinecs_geometry::FileError;
#[cfg(any(test, feature = "test-support"))]
use vinecs_geometry::io::write_atomic;

/// A parsed node.
#[derive(Clone, Debug, PartialEq)]
pub enum Node {
    /// A scalar as written, quotes removed.
    Scalar(String),
    Seq(Vec<Node>),
    Map(Vec<(String, Node)>),
    /// An `!!opencv-matrix`: `rows × cols` values, row-major.
    Matrix {
        rows: usize,
        cols: usize,
        data: Vec<f64>,
    },
}

impl Node {
    /// The value of `key` in a mapping.
    pub fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// A short name of the node's kind, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Node::Scalar(_) => "scalar",
            Node::Seq(_) => "sequence",
            Node::Map(_) => "mapping",
            Node::Matrix { .. } => "matrix",
        }
    }
}

/// A top-level entry: key, value and the line of the key.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub key: String,
    pub value: Node,
    pub line: usize,
}

/// A parsed FileStorage YAML file: its top-level mapping, in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Storage {
    pub entries: Vec<Entry>,
}

impl Storage {
    /// The entry of `key`.
    pub fn get(&self, key: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.key == key)
    }
}

struct Line<'a> {
    number: usize,
    indent: usize,
    text: &'a str,
}

/// The largest matrix accepted (values), far above any camera file's needs.
const MAX_MATRIX_VALUES: usize = 1 << 20;
/// The deepest nesting accepted.
const MAX_DEPTH: usize = 32;

/// Parses FileStorage YAML text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Storage, FileError> {
    let mut lines = Vec::new();
    let mut seen_content = false;
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        let raw = raw.trim_end_matches('\r');
        let trimmed = raw.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        if raw.starts_with('%') {
            if seen_content {
                return Err(FileError::parse(
                    path,
                    number,
                    "yaml",
                    "a directive after the document started",
                ));
            }
            continue;
        }
        if raw == "---" || raw.starts_with("--- ") {
            if seen_content {
                return Err(FileError::parse(
                    path,
                    number,
                    "yaml",
                    "a second document; camera files hold one",
                ));
            }
            continue;
        }
        if raw == "..." {
            break;
        }
        let indent = raw.len() - trimmed.len();
        if raw[..indent].contains('\t') {
            return Err(FileError::parse(
                path,
                number,
                "yaml",
                "tab in indentation (YAML indents with spaces)",
            ));
        }
        seen_content = true;
        lines.push(Line {
            number,
            indent,
            text: trimmed,
        });
    }
    let mut parser = Parser { lines, at: 0, path };
    if parser.lines.is_empty() {
        return Ok(Storage::default());
    }
    if parser.lines[0].indent != 0 {
        return Err(parser.err(0, "the top-level mapping must start in column 1"));
    }
    let mut entries = Vec::new();
    while parser.at < parser.lines.len() {
        let line = &parser.lines[parser.at];
        if line.indent != 0 {
            return Err(parser.err(parser.at, "unexpected indentation"));
        }
        let number = line.number;
        let (key, value) = parser.map_entry(0, 0)?;
        if entries.iter().any(|e: &Entry| e.key == key) {
            return Err(FileError::parse(path, number, &key, "key appears twice"));
        }
        entries.push(Entry {
            key,
            value,
            line: number,
        });
    }
    Ok(Storage { entries })
}

struct Parser<'a, 'p> {
    lines: Vec<Line<'a>>,
    at: usize,
    path: &'p Path,
}

/// Splits `key: rest` (or `key:` at the end); the key may be quoted.
fn split_key(text: &str) -> Option<(String, &str)> {
    if let Some(q) = text.chars().next().filter(|c| *c == '"' || *c == '\'') {
        let end = text[1..].find(q)? + 1;
        let rest = text[end + 1..].strip_prefix(':')?;
        if !(rest.is_empty() || rest.starts_with(' ')) {
            return None;
        }
        return Some((text[1..end].to_string(), rest.trim_start()));
    }
    let mut search = 0;
    loop {
        let colon = text[search..].find(':')? + search;
        let rest = &text[colon + 1..];
        if rest.is_empty() || rest.starts_with(' ') {
            let key = text[..colon].trim_end();
            if key.is_empty() {
                return None;
            }
            return Some((key.to_string(), rest.trim_start()));
        }
        search = colon + 1;
    }
}

fn unquote(s: &str) -> String {
    let s = s.trim();
    for q in ['"', '\''] {
        if s.len() >= 2 && s.starts_with(q) && s.ends_with(q) {
            return s[1..s.len() - 1].to_string();
        }
    }
    s.to_string()
}

/// Removes a trailing ` # comment` outside quotes.
fn strip_comment(s: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev = ' ';
    for (i, c) in s.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '"' || c == '\'' => quote = Some(c),
            None if c == '#' && prev == ' ' => return s[..i].trim_end(),
            None => {}
        }
        prev = c;
    }
    s
}

impl Parser<'_, '_> {
    fn err(&self, at: usize, message: impl Into<String>) -> FileError {
        let line = self
            .lines
            .get(at)
            .or(self.lines.last())
            .map_or(1, |l| l.number);
        FileError::parse(self.path, line, "yaml", message)
    }

    fn indent_at(&self, at: usize) -> Option<usize> {
        self.lines.get(at).map(|l| l.indent)
    }

    /// One `key: value` line at `indent` and whatever belongs to it.
    fn map_entry(&mut self, indent: usize, depth: usize) -> Result<(String, Node), FileError> {
        let at = self.at;
        let text = strip_comment(self.lines[at].text);
        let (key, rest) = split_key(text)
            .ok_or_else(|| self.err(at, format!("expected `key: value`, found `{text}`")))?;
        self.at += 1;
        let value = self.value(rest, at, indent, depth, true)?;
        Ok((key, value))
    }

    /// The value after `key:` (`in_map`) or `- ` on line `at`, whose parent is at `indent`.
    fn value(
        &mut self,
        rest: &str,
        at: usize,
        indent: usize,
        depth: usize,
        in_map: bool,
    ) -> Result<Node, FileError> {
        if depth > MAX_DEPTH {
            return Err(self.err(at, "nesting too deep"));
        }
        let (tag, rest) = match rest.strip_prefix("!!") {
            Some(t) => {
                let (tag, after) = t.split_once(' ').unwrap_or((t, ""));
                (Some(tag.to_string()), after.trim_start())
            }
            None => (None, rest),
        };
        if rest.starts_with('&') || rest.starts_with('*') {
            return Err(self.err(at, "YAML anchors and aliases are not supported"));
        }
        if rest.starts_with('|') || rest.starts_with('>') {
            return Err(self.err(at, "YAML block scalars are not supported"));
        }
        if rest.starts_with('{') {
            return Err(self.err(at, "YAML flow mappings (`{ … }`) are not supported"));
        }
        let node = if rest.starts_with('[') {
            self.flow_sequence(rest, at)?
        } else if !rest.is_empty() {
            Node::Scalar(unquote(rest))
        } else {
            match self.indent_at(self.at) {
                Some(i) if i > indent => self.block(i, depth + 1)?,
                // `key:` followed by `- item` at the key's own indentation.
                Some(i)
                    if i == indent
                        && in_map
                        && tag.is_none()
                        && (self.lines[self.at].text == "-"
                            || self.lines[self.at].text.starts_with("- ")) =>
                {
                    self.sequence(i, depth + 1)?
                }
                _ => Node::Scalar(String::new()),
            }
        };
        match tag.as_deref() {
            None => Ok(node),
            Some("opencv-matrix") => self.matrix(node, at),
            Some(t) => Err(self.err(at, format!("unsupported tag `!!{t}`"))),
        }
    }

    /// A block (mapping or sequence) whose lines are at `indent`.
    fn block(&mut self, indent: usize, depth: usize) -> Result<Node, FileError> {
        let first = self.lines[self.at].text;
        if first == "-" || first.starts_with("- ") {
            return self.sequence(indent, depth);
        }
        let mut entries: Vec<(String, Node)> = Vec::new();
        while let Some(i) = self.indent_at(self.at) {
            if i < indent {
                break;
            }
            if i > indent {
                return Err(self.err(self.at, "unexpected indentation"));
            }
            let at = self.at;
            let (key, value) = self.map_entry(indent, depth)?;
            if entries.iter().any(|(k, _)| *k == key) {
                return Err(self.err(at, format!("key `{key}` appears twice")));
            }
            entries.push((key, value));
        }
        Ok(Node::Map(entries))
    }

    fn sequence(&mut self, indent: usize, depth: usize) -> Result<Node, FileError> {
        let mut items = Vec::new();
        while let Some(i) = self.indent_at(self.at) {
            if i < indent {
                break;
            }
            if i > indent {
                return Err(self.err(self.at, "unexpected indentation"));
            }
            let at = self.at;
            let text = strip_comment(self.lines[at].text);
            let rest = match text.strip_prefix('-') {
                Some(r) if r.is_empty() || r.starts_with(' ') => r.trim_start(),
                _ => break,
            };
            if split_key(rest).is_some() && !rest.starts_with('[') && !rest.starts_with('"') {
                return Err(self.err(at, "mappings inside sequences are not supported"));
            }
            self.at += 1;
            items.push(self.value(rest, at, indent, depth, false)?);
        }
        Ok(Node::Seq(items))
    }

    /// `[a, b, …]`, continued over the following lines until the bracket closes.
    fn flow_sequence(&mut self, first: &str, at: usize) -> Result<Node, FileError> {
        let mut text = first.to_string();
        loop {
            let inside = text.trim_end();
            if inside.ends_with(']') {
                break;
            }
            if self.at >= self.lines.len() {
                return Err(self.err(at, "unclosed `[`"));
            }
            text.push(' ');
            text.push_str(strip_comment(self.lines[self.at].text));
            self.at += 1;
        }
        let inner = text.trim();
        let inner = &inner[1..inner.len() - 1];
        if inner.contains('[') || inner.contains(']') {
            return Err(self.err(at, "nested flow sequences are not supported"));
        }
        let mut items = Vec::new();
        let mut quote: Option<char> = None;
        let mut current = String::new();
        for c in inner.chars() {
            match quote {
                Some(q) if c == q => {
                    quote = None;
                    current.push(c);
                }
                Some(_) => current.push(c),
                None if c == '"' || c == '\'' => {
                    quote = Some(c);
                    current.push(c);
                }
                None if c == ',' => {
                    items.push(Node::Scalar(unquote(&current)));
                    current.clear();
                }
                None => current.push(c),
            }
        }
        if quote.is_some() {
            return Err(self.err(at, "unclosed quote in a flow sequence"));
        }
        // An empty last item is YAML's trailing comma (`[a, b, ]`) or an empty `[ ]`.
        if !current.trim().is_empty() {
            items.push(Node::Scalar(unquote(&current)));
        }
        Ok(Node::Seq(items))
    }

    fn matrix(&self, node: Node, at: usize) -> Result<Node, FileError> {
        let bad =
            |m: String| FileError::parse(self.path, self.lines[at].number, "opencv-matrix", m);
        let count = |key: &str| -> Result<usize, FileError> {
            match node.get(key) {
                Some(Node::Scalar(s)) => s
                    .parse::<usize>()
                    .map_err(|_| bad(format!("`{key}: {s}` is not a count"))),
                Some(other) => Err(bad(format!("`{key}` is a {}", other.kind()))),
                None => Err(bad(format!("no `{key}`"))),
            }
        };
        let (rows, cols) = (count("rows")?, count("cols")?);
        let n = rows
            .checked_mul(cols)
            .filter(|&n| n <= MAX_MATRIX_VALUES)
            .ok_or_else(|| bad(format!("{rows}×{cols} is too large")))?;
        match node.get("dt") {
            Some(Node::Scalar(dt))
                if matches!(dt.as_str(), "d" | "f" | "i" | "u" | "s" | "c" | "w") => {}
            Some(Node::Scalar(dt)) => {
                return Err(bad(format!(
                    "`dt: {dt}`: only single-channel matrices (d, f, i, u, s, c, w) are supported"
                )));
            }
            _ => return Err(bad("no `dt`".into())),
        }
        let items = match node.get("data") {
            Some(Node::Seq(items)) => items,
            Some(other) => {
                return Err(bad(format!("`data` is a {}, expected `[…]`", other.kind())));
            }
            None => return Err(bad("no `data`".into())),
        };
        if items.len() != n {
            return Err(bad(format!(
                "{rows}×{cols} matrix with {} values in `data`",
                items.len()
            )));
        }
        let data = items
            .iter()
            .map(|v| match v {
                Node::Scalar(s) => {
                    parse_number(s).ok_or_else(|| bad(format!("`{s}` is not a number")))
                }
                other => Err(bad(format!("a {} inside `data`", other.kind()))),
            })
            .collect::<Result<Vec<f64>, FileError>>()?;
        Ok(Node::Matrix { rows, cols, data })
    }
}

/// A YAML / OpenCV number: decimal, `1.`, exponents, `.nan`, `.inf`, `-.inf`.
pub fn parse_number(s: &str) -> Option<f64> {
    let s = s.trim();
    match s.to_ascii_lowercase().as_str() {
        ".nan" => return Some(f64::NAN),
        ".inf" | "+.inf" => return Some(f64::INFINITY),
        "-.inf" => return Some(f64::NEG_INFINITY),
        _ => {}
    }
    if s.is_empty()
        || s.chars()
            .any(|c| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
    {
        return None;
    }
    s.parse::<f64>().ok()
}

#[cfg(any(test, feature = "test-support"))]
/// Writes a FileStorage YAML file atomically: scalars, sequences of scalars and matrices,
/// in the layout OpenCV writes (3-space indent, `data` 4 values a line).
pub fn write(path: &Path, entries: &[(String, Node)]) -> Result<(), FileError> {
    let mut out = String::from("%YAML:1.0\n---\n");
    for (key, node) in entries {
        match node {
            Node::Scalar(s) => {
                let _ = writeln!(out, "{key}: {}", quote_if_needed(s));
            }
            Node::Seq(items) => {
                let _ = writeln!(out, "{key}:");
                for item in items {
                    match item {
                        Node::Scalar(s) => {
                            let _ = writeln!(out, "   - \"{}\"", s.replace('"', "\\\""));
                        }
                        other => {
                            return Err(FileError::invalid(
                                path,
                                format!("cannot write a {} inside a sequence", other.kind()),
                            ));
                        }
                    }
                }
            }
            Node::Matrix { rows, cols, data } => {
                let _ = writeln!(
                    out,
                    "{key}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d"
                );
                let values: Vec<String> = data.iter().map(|v| format_number(*v)).collect();
                let lines: Vec<String> = values.chunks(4).map(|c| c.join(", ")).collect();
                let _ = writeln!(out, "   data: [ {} ]", lines.join(",\n       "));
            }
            Node::Map(_) => {
                return Err(FileError::invalid(
                    path,
                    format!("{key}: nested mappings are not written"),
                ));
            }
        }
    }
    write_atomic(path, |w| w.write_all(out.as_bytes()))
}

#[cfg(any(test, feature = "test-support"))]
/// Shortest text that reads back to the same f64, in YAML spelling for non-finite values.
fn format_number(v: f64) -> String {
    if v.is_nan() {
        ".nan".into()
    } else if v.is_infinite() {
        if v > 0.0 {
            ".inf".into()
        } else {
            "-.inf".into()
        }
    } else {
        format!("{v:?}")
    }
}

#[cfg(any(test, feature = "test-support"))]
fn quote_if_needed(s: &str) -> String {
    if parse_number(s).is_some() && !s.is_empty() {
        s.to_string()
    } else {
        format!("\"{}\"", s.replace('"', "\\\""))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = "%YAML:1.0\r\n---\r\nnames:\r\n   - \"1\"\r\n   - \"cam 2\"\r\nK_1: !!opencv-matrix\r\n   rows: 3\r\n   cols: 3\r\n   dt: d\r\n   data: [ 1.1200000000000000e+03, 0., 5.1150000000000000e+02, 0.,\r\n       1.1250000000000000e+03, 5.1200000000000000e+02, 0., 0., 1. ]\r\nH_1: 1024  # rows\r\nnested:\r\n  a: [x, 'y, z']\r\n  b:\r\n    - 3\r\nlist:\r\n- q\r\n";

    #[test]
    fn parses_opencv_style_yaml() {
        let s = parse(EXAMPLE, Path::new("intri.yml")).unwrap();
        let keys: Vec<&str> = s.entries.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["names", "K_1", "H_1", "nested", "list"]);
        assert_eq!(
            s.get("names").unwrap().value,
            Node::Seq(vec![Node::Scalar("1".into()), Node::Scalar("cam 2".into())])
        );
        let Node::Matrix { rows, cols, data } = &s.get("K_1").unwrap().value else {
            panic!("K_1 is not a matrix");
        };
        assert_eq!((*rows, *cols), (3, 3));
        assert_eq!(
            data,
            &[1120.0, 0.0, 511.5, 0.0, 1125.0, 512.0, 0.0, 0.0, 1.0]
        );
        assert_eq!(s.get("K_1").unwrap().line, 6);
        assert_eq!(s.get("H_1").unwrap().value, Node::Scalar("1024".into()));
        let nested = &s.get("nested").unwrap().value;
        assert_eq!(
            nested.get("a"),
            Some(&Node::Seq(vec![
                Node::Scalar("x".into()),
                Node::Scalar("y, z".into())
            ]))
        );
        assert_eq!(
            nested.get("b"),
            Some(&Node::Seq(vec![Node::Scalar("3".into())]))
        );
        assert_eq!(
            s.get("list").unwrap().value,
            Node::Seq(vec![Node::Scalar("q".into())])
        );
    }

    #[test]
    fn write_then_parse_is_exact() {
        let entries = vec![
            (
                "names".to_string(),
                Node::Seq(vec![Node::Scalar("a".into()), Node::Scalar("01".into())]),
            ),
            ("W_a".to_string(), Node::Scalar("640".into())),
            (
                "M".to_string(),
                Node::Matrix {
                    rows: 2,
                    cols: 3,
                    data: vec![0.1, -2.5e-17, 1.0 / 3.0, 7.0, f64::MAX, -0.0],
                },
            ),
        ];
        let path = std::env::temp_dir().join(format!("vinecs-fs-{}.yml", std::process::id()));
        write(&path, &entries).unwrap();
        let back = parse(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let got: Vec<(String, Node)> = back.entries.into_iter().map(|e| (e.key, e.value)).collect();
        assert_eq!(got, entries);
    }

    #[test]
    fn bad_yaml_names_the_line() {
        let path = Path::new("x.yml");
        let cases = [
            ("a: 1\n  b: 2\n", "x.yml:2: yaml: unexpected indentation"),
            (
                "K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1, 2 ]\n",
                "x.yml:1: opencv-matrix: 3×3 matrix with 2 values",
            ),
            (
                "K: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 1, 2,\n",
                "x.yml:5: yaml: unclosed `[`",
            ),
            (
                "K: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: d\n   data: [ one ]\n",
                "`one` is not a number",
            ),
            (
                "K: !!opencv-matrix\n   rows: 99999999999\n   cols: 99999999999\n   dt: d\n   data: [ 1 ]\n",
                "too large",
            ),
            ("K: &a 3\n", "x.yml:1: yaml: YAML anchors"),
            ("K: 1\nK: 2\n", "x.yml:2: K: key appears twice"),
            ("just text\n", "x.yml:1: yaml: expected `key: value`"),
            ("a: 1\n---\nb: 2\n", "x.yml:2: yaml: a second document"),
            ("K: !!python/object 3\n", "unsupported tag"),
        ];
        for (text, expected) in cases {
            let msg = parse(text, path).unwrap_err().to_string();
            assert!(
                msg.contains(expected),
                "`{msg}` should contain `{expected}`"
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(512))]
        #[test]
        fn parse_never_panics(cut in 0usize..400, junk in "[ -~\n\t]{0,40}", at in 0usize..400) {
            let mut text = EXAMPLE.to_string();
            let at = at.min(text.len());
            let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            text.insert_str(at, &junk);
            let cut = (0..=cut.min(text.len())).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            let _ = parse(&text[..cut], Path::new("f.yml"));
            let _ = parse(&junk, Path::new("f.yml"));
        }
    }
}
