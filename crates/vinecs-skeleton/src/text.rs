//! Small helpers shared by the text readers and writers.

use std::path::Path;
use vinecs_geometry::FileError;

/// Lines of a text file with 1-based numbers, `\r` stripped.
pub(crate) struct LineCursor<'a> {
    lines: std::iter::Peekable<std::iter::Enumerate<std::str::Lines<'a>>>,
    pub(crate) path: &'a Path,
    /// Number of the last line returned (0 before the first).
    pub(crate) line: usize,
}

impl<'a> LineCursor<'a> {
    pub(crate) fn new(text: &'a str, path: &'a Path) -> Self {
        LineCursor {
            lines: text.lines().enumerate().peekable(),
            path,
            line: 0,
        }
    }

    /// The next line that is not blank, trimmed of trailing `\r`.
    pub(crate) fn next_nonblank(&mut self) -> Option<(usize, &'a str)> {
        for (i, l) in self.lines.by_ref() {
            let l = l.trim_end_matches('\r');
            self.line = i + 1;
            if !l.trim().is_empty() {
                return Some((i + 1, l));
            }
        }
        None
    }

    /// The next non-blank line, or an "unexpected end of file" error naming `field`.
    pub(crate) fn expect(&mut self, field: &str) -> Result<(usize, &'a str), FileError> {
        match self.next_nonblank() {
            Some(x) => Ok(x),
            None => Err(FileError::parse(
                self.path,
                self.line + 1,
                field,
                "unexpected end of file",
            )),
        }
    }

    pub(crate) fn err(&self, line: usize, field: &str, msg: impl Into<String>) -> FileError {
        FileError::parse(self.path, line, field, msg)
    }
}

/// Parses a finite `f64`, naming the line and field on failure.
pub(crate) fn parse_f64(
    tok: Option<&str>,
    path: &Path,
    line: usize,
    field: &str,
) -> Result<f64, FileError> {
    let tok = tok.ok_or_else(|| FileError::parse(path, line, field, "missing value"))?;
    match tok.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(FileError::parse(
            path,
            line,
            field,
            format!("`{tok}` is not finite"),
        )),
        Err(_) => Err(FileError::parse(
            path,
            line,
            field,
            format!("`{tok}` is not a number"),
        )),
    }
}

/// Parses a `usize`, naming the line and field on failure.
pub(crate) fn parse_usize(
    tok: Option<&str>,
    path: &Path,
    line: usize,
    field: &str,
) -> Result<usize, FileError> {
    let tok = tok.ok_or_else(|| FileError::parse(path, line, field, "missing value"))?;
    tok.parse::<usize>().map_err(|_| {
        FileError::parse(
            path,
            line,
            field,
            format!("`{tok}` is not a non-negative integer"),
        )
    })
}

/// Parses `key: N` header lines.
pub(crate) fn parse_count_header(
    text: &str,
    key: &str,
    path: &Path,
    line: usize,
) -> Result<usize, FileError> {
    let rest = text
        .trim()
        .strip_prefix(key)
        .and_then(|r| r.strip_prefix(':'));
    match rest {
        Some(r) => parse_usize(Some(r.trim()), path, line, key),
        None => Err(FileError::parse(
            path,
            line,
            key,
            format!("expected `{key}: N`, found `{}`", text.trim()),
        )),
    }
}

/// A capacity hint that never trusts a count read from a file beyond a sane bound.
pub(crate) fn cap(n: usize) -> usize {
    n.min(1 << 16)
}

/// Converts a value in internal units back to file units (`internal × factor`), chosen
/// so that reading it back (`file / factor`) gives exactly `internal` whenever such a
/// file value exists near the product.
pub(crate) fn to_file_units(internal: f64, factor: f64) -> f64 {
    let c = internal * factor;
    if c / factor == internal {
        return c;
    }
    let (mut up, mut down) = (c, c);
    for _ in 0..8 {
        up = up.next_up();
        down = down.next_down();
        if up / factor == internal {
            return up;
        }
        if down / factor == internal {
            return down;
        }
    }
    c
}

/// Millimetres per metre in Skeletool files.
pub(crate) const MM_PER_M: f64 = 1000.0;
