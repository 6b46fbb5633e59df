//! NumPy files without Python: `.npy` arrays (numeric dtypes, C or Fortran order),
//! pickled object arrays (the subset `np.save` writes for dicts of arrays, such as
//! ZJU-MoCap's `annots.npy`) and `.npz` archives (stored or deflated zip entries).
//!
//! The pickle reader understands protocols 2–5 for: `None`, booleans, ints, floats,
//! strings, bytes, tuples, lists, dicts, memo get/put, frames, and the three globals
//! numpy emits: `numpy.(_)core.multiarray._reconstruct` + `BUILD` (arrays, numeric or
//! object), `numpy.dtype` (+ `BUILD` for the byte order) and
//! `numpy.(_)core.multiarray.scalar` (numpy scalars), plus `_codecs.encode` (how
//! protocol 2 stores bytes). Anything else (arbitrary classes) is refused with an error
//! naming the global: the reader never executes code.

use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::read_bytes;

#[cfg(any(test, feature = "test-support"))]
mod write;
#[cfg(any(test, feature = "test-support"))]
pub use write::{
    npy_bytes, npy_object_bytes, pickle_bytes, write_npy, write_npy_object, write_npz,
};

/// A numeric n-dimensional array, values widened to f64, in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl NdArray {
    /// An array of `shape` holding `data` (C order); panics if the sizes differ.
    pub fn new(shape: Vec<usize>, data: Vec<f64>) -> Self {
        assert_eq!(shape.iter().product::<usize>(), data.len());
        NdArray { shape, data }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// A value decoded from a pickle.
#[derive(Clone, Debug, PartialEq)]
pub enum PyValue {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<PyValue>),
    Tuple(Vec<PyValue>),
    Dict(Vec<(PyValue, PyValue)>),
    /// A numeric numpy array.
    Array(NdArray),
    /// A numpy object array (shape, elements in C order).
    ObjectArray(Vec<usize>, Vec<PyValue>),
    /// A global reference (module, name), before it is called.
    Global(String, String),
    /// A numpy dtype: kind, item size, little endian.
    Dtype(Dtype),
    /// `_reconstruct(ndarray, ...)` before its `BUILD`.
    PendingArray,
}

impl PyValue {
    /// Looks a string key up in a dict.
    pub fn get(&self, key: &str) -> Option<&PyValue> {
        match self {
            PyValue::Dict(items) => items
                .iter()
                .find(|(k, _)| matches!(k, PyValue::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }

    /// The elements of a list, tuple or 1-d object array.
    pub fn items(&self) -> Option<&[PyValue]> {
        match self {
            PyValue::List(v) | PyValue::Tuple(v) => Some(v),
            PyValue::ObjectArray(_, v) => Some(v),
            _ => None,
        }
    }

    /// A short name of the value's type, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            PyValue::None => "None",
            PyValue::Bool(_) => "bool",
            PyValue::Int(_) => "int",
            PyValue::Float(_) => "float",
            PyValue::Str(_) => "str",
            PyValue::Bytes(_) => "bytes",
            PyValue::List(_) => "list",
            PyValue::Tuple(_) => "tuple",
            PyValue::Dict(_) => "dict",
            PyValue::Array(_) => "ndarray",
            PyValue::ObjectArray(..) => "object ndarray",
            PyValue::Global(..) => "global",
            PyValue::Dtype(_) => "dtype",
            PyValue::PendingArray => "unbuilt ndarray",
        }
    }

    /// A numeric value as an array: arrays as they are, numbers as 0-d arrays, lists
    /// of numbers (nested) as arrays.
    pub fn to_array(&self) -> Option<NdArray> {
        match self {
            PyValue::Array(a) => Some(a.clone()),
            PyValue::Int(i) => Some(NdArray::new(vec![], vec![*i as f64])),
            PyValue::Float(f) => Some(NdArray::new(vec![], vec![*f])),
            PyValue::Bool(b) => Some(NdArray::new(vec![], vec![*b as u8 as f64])),
            PyValue::List(v) | PyValue::Tuple(v) | PyValue::ObjectArray(_, v) => {
                let parts: Vec<NdArray> = v.iter().map(|x| x.to_array()).collect::<Option<_>>()?;
                let inner = parts.first().map(|p| p.shape.clone()).unwrap_or_default();
                if parts.iter().any(|p| p.shape != inner) {
                    return None;
                }
                let mut shape = vec![parts.len()];
                shape.extend(inner);
                Some(NdArray::new(
                    shape,
                    parts.into_iter().flat_map(|p| p.data).collect(),
                ))
            }
            _ => None,
        }
    }
}

/// A numpy dtype: kind (`f`, `i`, `u`, `b`, `O`), item size in bytes, byte order.
#[derive(Clone, Debug, PartialEq)]
pub struct Dtype {
    pub kind: char,
    pub size: usize,
    pub little_endian: bool,
}

impl Dtype {
    /// Parses a descr such as `<f8`, `|u1`, `f4`, `O8`.
    pub fn parse(descr: &str) -> Result<Self, String> {
        let (order, rest) = match descr.chars().next() {
            Some(c @ ('<' | '>' | '|' | '=')) => (c, &descr[1..]),
            _ => ('=', descr),
        };
        let mut chars = rest.chars();
        let kind = chars
            .next()
            .ok_or_else(|| format!("empty dtype `{descr}`"))?;
        let size_text: String = chars.collect();
        let size = if size_text.is_empty() && kind == 'O' {
            8
        } else {
            size_text
                .parse::<usize>()
                .map_err(|_| format!("unsupported dtype `{descr}`"))?
        };
        let ok = match kind {
            'f' => matches!(size, 4 | 8),
            'i' | 'u' => matches!(size, 1 | 2 | 4 | 8),
            'b' => size == 1,
            'O' => true,
            _ => false,
        };
        if !ok {
            return Err(format!(
                "unsupported dtype `{descr}` (supported: float32/64, (u)int8-64, bool, object)"
            ));
        }
        Ok(Dtype {
            kind,
            size,
            little_endian: order != '>',
        })
    }

    fn decode(&self, bytes: &[u8]) -> Vec<f64> {
        bytes
            .chunks_exact(self.size)
            .map(|c| {
                let mut b = [0u8; 8];
                b[..self.size].copy_from_slice(c);
                if !self.little_endian {
                    b[..self.size].reverse();
                }
                match (self.kind, self.size) {
                    ('f', 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                    ('f', _) => f64::from_le_bytes(b),
                    ('i', n) => {
                        let shift = 64 - 8 * n as u32;
                        ((i64::from_le_bytes(b) << shift) >> shift) as f64
                    }
                    _ => u64::from_le_bytes(b) as f64,
                }
            })
            .collect()
    }
}

fn to_c_order(shape: &[usize], fortran: Vec<f64>) -> Vec<f64> {
    if shape.len() < 2 {
        return fortran;
    }
    let n = fortran.len();
    let mut out = vec![0.0; n];
    // Fortran index of C-order element: iterate C order, compute column-major offset.
    let mut idx = vec![0usize; shape.len()];
    for slot in out.iter_mut() {
        let mut off = 0;
        let mut stride = 1;
        for (d, &s) in shape.iter().enumerate() {
            off += idx[d] * stride;
            stride *= s;
        }
        *slot = fortran[off];
        for d in (0..shape.len()).rev() {
            idx[d] += 1;
            if idx[d] < shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

/// The contents of a `.npy` file: a numeric array, or a pickled object.
#[derive(Clone, Debug, PartialEq)]
pub enum NpyContent {
    Array(NdArray),
    /// An object array (`allow_pickle=True`), decoded from its pickle.
    Object(PyValue),
}

fn header_field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let k = format!("'{key}'");
    let at = header.find(&k)? + k.len();
    let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
    Some(rest)
}

/// Parses `.npy` bytes; `path` names the file in errors.
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<NpyContent, FileError> {
    let bad = |msg: String| FileError::invalid(path, msg);
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file (missing the \\x93NUMPY magic)".into()));
    }
    let major = bytes[6];
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated .npy header".into()));
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
        v => return Err(bad(format!("unsupported .npy version {v}"))),
    };
    let header = bytes
        .get(start..start + len)
        .ok_or_else(|| bad("truncated .npy header".into()))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("header is not text".into()))?;
    let body = &bytes[start + len..];
    let descr = header_field(header, "descr")
        .and_then(|r| {
            let q = r.chars().next()?;
            let r = &r[1..];
            Some(&r[..r.find(q)?])
        })
        .ok_or_else(|| bad(format!("header has no 'descr': {header}")))?;
    let fortran = header_field(header, "fortran_order")
        .map(|r| r.starts_with("True"))
        .ok_or_else(|| bad(format!("header has no 'fortran_order': {header}")))?;
    let shape_text = header_field(header, "shape")
        .and_then(|r| r.strip_prefix('('))
        .and_then(|r| r.split_once(')'))
        .map(|(s, _)| s)
        .ok_or_else(|| bad(format!("header has no 'shape': {header}")))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad(format!("bad shape ({shape_text})")))?;
    let dtype = Dtype::parse(descr).map_err(&bad)?;
    if dtype.kind == 'O' {
        let value = parse_pickle(body).map_err(|m| bad(format!("pickled object array: {m}")))?;
        return Ok(NpyContent::Object(value));
    }
    let count: usize = shape.iter().product();
    let need = count * dtype.size;
    if body.len() < need {
        return Err(bad(format!(
            "data is truncated: shape {shape:?} of {descr} needs {need} bytes, the file has {}",
            body.len()
        )));
    }
    let data = dtype.decode(&body[..need]);
    let data = if fortran {
        to_c_order(&shape, data)
    } else {
        data
    };
    Ok(NpyContent::Array(NdArray { shape, data }))
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyContent, FileError> {
    parse_npy(&read_bytes(path)?, path)
}

// ---------------------------------------------------------------------------------
// Pickle

struct Unpickler<'a> {
    data: &'a [u8],
    pos: usize,
    stack: Vec<PyValue>,
    marks: Vec<usize>,
    memo: std::collections::HashMap<u32, PyValue>,
}

impl<'a> Unpickler<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| format!("truncated pickle at byte {}", self.pos))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<usize, String> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]) as usize)
    }
    fn u32(&mut self) -> Result<usize, String> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    }
    fn u64(&mut self) -> Result<usize, String> {
        let b = self.take(8)?;
        usize::try_from(u64::from_le_bytes(b.try_into().unwrap()))
            .map_err(|_| "length too large".to_string())
    }
    fn line(&mut self) -> Result<String, String> {
        let rest = &self.data[self.pos..];
        let n = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or("unterminated text line in pickle")?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }
    fn pop(&mut self) -> Result<PyValue, String> {
        self.stack
            .pop()
            .ok_or_else(|| format!("pickle stack underflow at byte {}", self.pos))
    }
    fn pop_mark(&mut self) -> Result<Vec<PyValue>, String> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| format!("pickle MARK missing at byte {}", self.pos))?;
        if m > self.stack.len() {
            return Err("corrupt pickle MARK".into());
        }
        Ok(self.stack.split_off(m))
    }
    fn text(&mut self, n: usize) -> Result<PyValue, String> {
        let b = self.take(n)?;
        Ok(PyValue::Str(
            std::str::from_utf8(b)
                .map_err(|_| "string is not UTF-8".to_string())?
                .to_string(),
        ))
    }
    fn top_mut(&mut self) -> Result<&mut PyValue, String> {
        self.stack
            .last_mut()
            .ok_or_else(|| "pickle stack underflow".to_string())
    }
}

fn is_multiarray(module: &str) -> bool {
    matches!(module, "numpy.core.multiarray" | "numpy._core.multiarray")
}

fn call(func: PyValue, args: PyValue) -> Result<PyValue, String> {
    let args = match args {
        PyValue::Tuple(a) => a,
        other => return Err(format!("REDUCE arguments are a {}", other.type_name())),
    };
    let PyValue::Global(module, name) = func else {
        return Err(format!("REDUCE calls a {}", func.type_name()));
    };
    match (module.as_str(), name.as_str()) {
        (m, "_reconstruct") if is_multiarray(m) => Ok(PyValue::PendingArray),
        ("numpy", "dtype") => match args.first() {
            Some(PyValue::Str(d)) => Ok(PyValue::Dtype(Dtype::parse(d)?)),
            _ => Err("numpy.dtype without a type string".into()),
        },
        (m, "scalar") if is_multiarray(m) => match (args.first(), args.get(1)) {
            (Some(PyValue::Dtype(d)), Some(PyValue::Bytes(b))) if d.kind != 'O' => {
                let v = d.decode(b);
                let x = *v.first().ok_or("empty numpy scalar")?;
                Ok(match d.kind {
                    'f' => PyValue::Float(x),
                    'b' => PyValue::Bool(x != 0.0),
                    _ => PyValue::Int(x as i64),
                })
            }
            _ => Err("unsupported numpy scalar".into()),
        },
        ("_codecs", "encode") => match args.first() {
            Some(PyValue::Str(s)) => {
                Ok(PyValue::Bytes(s.chars().map(|c| c as u32 as u8).collect()))
            }
            _ => Err("_codecs.encode without a string".into()),
        },
        _ => Err(format!(
            "unsupported pickled object {module}.{name} (only numpy arrays, dtypes, scalars and plain Python values are read)"
        )),
    }
}

fn build(obj: &mut PyValue, state: PyValue) -> Result<(), String> {
    match obj {
        PyValue::Dtype(d) => {
            if let PyValue::Tuple(s) = &state
                && let Some(PyValue::Str(order)) = s.get(1)
            {
                d.little_endian = order != ">";
            }
            Ok(())
        }
        PyValue::PendingArray => {
            let PyValue::Tuple(s) = state else {
                return Err("ndarray state is not a tuple".into());
            };
            if s.len() != 5 {
                return Err(format!("ndarray state has {} fields, expected 5", s.len()));
            }
            let shape: Vec<usize> = match &s[1] {
                PyValue::Tuple(t) => t
                    .iter()
                    .map(|v| match v {
                        PyValue::Int(i) if *i >= 0 => Ok(*i as usize),
                        _ => Err("bad ndarray shape".to_string()),
                    })
                    .collect::<Result<_, _>>()?,
                _ => return Err("ndarray shape is not a tuple".into()),
            };
            let PyValue::Dtype(dtype) = &s[2] else {
                return Err("ndarray dtype missing".into());
            };
            let fortran = matches!(s[3], PyValue::Bool(true));
            let count: usize = shape.iter().product();
            *obj = if dtype.kind == 'O' {
                let items = match &s[4] {
                    PyValue::List(v) => v.clone(),
                    _ => return Err("object ndarray data is not a list".into()),
                };
                if items.len() != count {
                    return Err("object ndarray size does not match its shape".into());
                }
                PyValue::ObjectArray(shape, items)
            } else {
                let PyValue::Bytes(raw) = &s[4] else {
                    return Err("ndarray data is not bytes".into());
                };
                if raw.len() != count * dtype.size {
                    return Err(format!(
                        "ndarray of shape {shape:?} needs {} bytes, found {}",
                        count * dtype.size,
                        raw.len()
                    ));
                }
                let data = dtype.decode(raw);
                let data = if fortran {
                    to_c_order(&shape, data)
                } else {
                    data
                };
                PyValue::Array(NdArray { shape, data })
            };
            Ok(())
        }
        other => Err(format!("BUILD on a {}", other.type_name())),
    }
}

/// Decodes a pickle (the supported subset, see the module docs).
pub fn parse_pickle(data: &[u8]) -> Result<PyValue, String> {
    let mut u = Unpickler {
        data,
        pos: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: Default::default(),
    };
    loop {
        let at = u.pos;
        let op = u.u8()?;
        match op {
            0x80 => {
                let proto = u.u8()?;
                if proto > 5 {
                    return Err(format!("pickle protocol {proto} is not supported"));
                }
            }
            0x95 => {
                u.u64()?;
            }
            b'.' => return u.pop(),
            b'(' => u.marks.push(u.stack.len()),
            b'}' => u.stack.push(PyValue::Dict(Vec::new())),
            b']' => u.stack.push(PyValue::List(Vec::new())),
            b')' => u.stack.push(PyValue::Tuple(Vec::new())),
            b'N' => u.stack.push(PyValue::None),
            0x88 => u.stack.push(PyValue::Bool(true)),
            0x89 => u.stack.push(PyValue::Bool(false)),
            b'K' => {
                let v = u.u8()? as i64;
                u.stack.push(PyValue::Int(v));
            }
            b'M' => {
                let v = u.u16()? as i64;
                u.stack.push(PyValue::Int(v));
            }
            b'J' => {
                let b = u.take(4)?;
                u.stack.push(PyValue::Int(
                    i32::from_le_bytes(b.try_into().unwrap()) as i64
                ));
            }
            0x8a => {
                let n = u.u8()? as usize;
                let b = u.take(n)?;
                if n > 8 {
                    return Err("integer too large".into());
                }
                let mut v = [if b.last().is_some_and(|&x| x & 0x80 != 0) {
                    0xff
                } else {
                    0
                }; 8];
                v[..n].copy_from_slice(b);
                u.stack.push(PyValue::Int(i64::from_le_bytes(v)));
            }
            b'G' => {
                let b = u.take(8)?;
                u.stack
                    .push(PyValue::Float(f64::from_be_bytes(b.try_into().unwrap())));
            }
            b'X' => {
                let n = u.u32()?;
                let v = u.text(n)?;
                u.stack.push(v);
            }
            0x8c => {
                let n = u.u8()? as usize;
                let v = u.text(n)?;
                u.stack.push(v);
            }
            0x8d => {
                let n = u.u64()?;
                let v = u.text(n)?;
                u.stack.push(v);
            }
            b'C' => {
                let n = u.u8()? as usize;
                let b = u.take(n)?.to_vec();
                u.stack.push(PyValue::Bytes(b));
            }
            b'B' => {
                let n = u.u32()?;
                let b = u.take(n)?.to_vec();
                u.stack.push(PyValue::Bytes(b));
            }
            0x8e => {
                let n = u.u64()?;
                let b = u.take(n)?.to_vec();
                u.stack.push(PyValue::Bytes(b));
            }
            b't' => {
                let items = u.pop_mark()?;
                u.stack.push(PyValue::Tuple(items));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if u.stack.len() < n {
                    return Err("pickle stack underflow in TUPLE".into());
                }
                let items = u.stack.split_off(u.stack.len() - n);
                u.stack.push(PyValue::Tuple(items));
            }
            b'l' => {
                let items = u.pop_mark()?;
                u.stack.push(PyValue::List(items));
            }
            b'd' => {
                let items = u.pop_mark()?;
                let mut d = Vec::new();
                let mut it = items.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
                u.stack.push(PyValue::Dict(d));
            }
            b'a' => {
                let v = u.pop()?;
                match u.top_mut()? {
                    PyValue::List(l) => l.push(v),
                    o => return Err(format!("APPEND to a {}", o.type_name())),
                }
            }
            b'e' => {
                let items = u.pop_mark()?;
                match u.top_mut()? {
                    PyValue::List(l) => l.extend(items),
                    o => return Err(format!("APPENDS to a {}", o.type_name())),
                }
            }
            b's' => {
                let v = u.pop()?;
                let k = u.pop()?;
                match u.top_mut()? {
                    PyValue::Dict(d) => d.push((k, v)),
                    o => return Err(format!("SETITEM on a {}", o.type_name())),
                }
            }
            b'u' => {
                let items = u.pop_mark()?;
                if items.len() % 2 != 0 {
                    return Err("SETITEMS with an odd number of values".into());
                }
                match u.top_mut()? {
                    PyValue::Dict(d) => {
                        let mut it = items.into_iter();
                        while let (Some(k), Some(v)) = (it.next(), it.next()) {
                            d.push((k, v));
                        }
                    }
                    o => return Err(format!("SETITEMS on a {}", o.type_name())),
                }
            }
            b'c' => {
                let module = u.line()?;
                let name = u.line()?;
                u.stack.push(PyValue::Global(module, name));
            }
            0x93 => {
                let name = u.pop()?;
                let module = u.pop()?;
                match (module, name) {
                    (PyValue::Str(m), PyValue::Str(n)) => u.stack.push(PyValue::Global(m, n)),
                    _ => return Err("STACK_GLOBAL without strings".into()),
                }
            }
            b'R' => {
                let args = u.pop()?;
                let func = u.pop()?;
                let v = call(func, args)?;
                u.stack.push(v);
            }
            0x81 => {
                // NEWOBJ: cls.__new__(cls, *args); only ndarray-like is meaningful here.
                let args = u.pop()?;
                let cls = u.pop()?;
                let v = call(cls, args)?;
                u.stack.push(v);
            }
            b'b' => {
                let state = u.pop()?;
                build(u.top_mut()?, state)?;
            }
            b'q' => {
                let i = u.u8()? as u32;
                let v = u.stack.last().cloned().ok_or("BINPUT on empty stack")?;
                u.memo.insert(i, v);
            }
            b'r' => {
                let i = u.u32()? as u32;
                let v = u
                    .stack
                    .last()
                    .cloned()
                    .ok_or("LONG_BINPUT on empty stack")?;
                u.memo.insert(i, v);
            }
            0x94 => {
                let i = u.memo.len() as u32;
                let v = u.stack.last().cloned().ok_or("MEMOIZE on empty stack")?;
                u.memo.insert(i, v);
            }
            b'h' | b'j' => {
                let i = if op == b'h' {
                    u.u8()? as u32
                } else {
                    u.u32()? as u32
                };
                let v = u
                    .memo
                    .get(&i)
                    .cloned()
                    .ok_or_else(|| format!("memo entry {i} missing"))?;
                u.stack.push(v);
            }
            0x32 => {
                let v = u.stack.last().cloned().ok_or("DUP on empty stack")?;
                u.stack.push(v);
            }
            b'0' => {
                u.pop()?;
            }
            _ => {
                return Err(format!("unsupported pickle opcode 0x{op:02x} at byte {at}"));
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// npz: zip archives of .npy entries

fn le16(b: &[u8], at: usize) -> Option<usize> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?) as usize)
}
fn le32(b: &[u8], at: usize) -> Option<usize> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize)
}
fn le64(b: &[u8], at: usize) -> Option<usize> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?) as usize)
}

/// The entries of a zip archive (name, uncompressed bytes). Stored and deflated
/// entries are read (deflate by `miniz_oxide`, bounded by the declared size); zip64 sizes are understood;
/// CRCs are checked.
pub fn read_zip(bytes: &[u8], path: &Path) -> Result<Vec<(String, Vec<u8>)>, FileError> {
    let bad = |m: String| FileError::invalid(path, m);
    let eocd = (0..bytes.len().saturating_sub(21))
        .rev()
        .take(65536 + 22)
        .find(|&i| bytes[i..].starts_with(b"PK\x05\x06"))
        .ok_or_else(|| bad("not a zip archive (no end-of-central-directory record)".into()))?;
    let corrupt = || bad("corrupt zip central directory".into());
    let mut count = le16(bytes, eocd + 10).ok_or_else(corrupt)?;
    let mut cd = le32(bytes, eocd + 16).ok_or_else(corrupt)?;
    if (count == 0xffff || cd == 0xffff_ffff)
        && eocd >= 20
        && bytes[eocd - 20..].starts_with(b"PK\x06\x07")
    {
        let z64 = le64(bytes, eocd - 12).ok_or_else(corrupt)?;
        if bytes.get(z64..z64 + 4) == Some(b"PK\x06\x06") {
            count = le64(bytes, z64 + 32).ok_or_else(corrupt)?;
            cd = le64(bytes, z64 + 48).ok_or_else(corrupt)?;
        }
    }
    let mut out = Vec::new();
    let mut p = cd;
    for _ in 0..count {
        if bytes.get(p..p + 4) != Some(b"PK\x01\x02") {
            return Err(corrupt());
        }
        let method = le16(bytes, p + 10).ok_or_else(corrupt)?;
        let crc = le32(bytes, p + 16).ok_or_else(corrupt)? as u32;
        let mut csize = le32(bytes, p + 20).ok_or_else(corrupt)?;
        let mut usize_ = le32(bytes, p + 24).ok_or_else(corrupt)?;
        let nlen = le16(bytes, p + 28).ok_or_else(corrupt)?;
        let xlen = le16(bytes, p + 30).ok_or_else(corrupt)?;
        let clen = le16(bytes, p + 32).ok_or_else(corrupt)?;
        let mut local = le32(bytes, p + 42).ok_or_else(corrupt)?;
        let name = bytes.get(p + 46..p + 46 + nlen).ok_or_else(corrupt)?;
        let name = String::from_utf8_lossy(name).into_owned();
        // zip64 extra field: values present only for the fields that are 0xffffffff.
        let extra = bytes
            .get(p + 46 + nlen..p + 46 + nlen + xlen)
            .ok_or_else(corrupt)?;
        let mut e = 0;
        while e + 4 <= extra.len() {
            let id = le16(extra, e).unwrap();
            let len = le16(extra, e + 2).unwrap();
            if id == 1 {
                let mut q = e + 4;
                for field in [&mut usize_, &mut csize, &mut local] {
                    if *field == 0xffff_ffff {
                        *field = le64(extra, q).ok_or_else(corrupt)?;
                        q += 8;
                    }
                }
            }
            e += 4 + len;
        }
        p += 46 + nlen + xlen + clen;
        if bytes.get(local..local + 4) != Some(b"PK\x03\x04") {
            return Err(bad(format!("entry {name}: bad local header")));
        }
        let start = local
            + 30
            + le16(bytes, local + 26).ok_or_else(corrupt)?
            + le16(bytes, local + 28).ok_or_else(corrupt)?;
        let raw = bytes
            .get(start..start.checked_add(csize).ok_or_else(corrupt)?)
            .ok_or_else(|| bad(format!("entry {name} is truncated")))?;
        let data = match method {
            0 => raw.to_vec(),
            8 => miniz_oxide::inflate::decompress_to_vec_with_limit(raw, usize_).map_err(|e| {
                if e.status == miniz_oxide::inflate::TINFLStatus::HasMoreOutput {
                    bad(format!(
                        "entry {name}: inflates to more than its declared {usize_} bytes"
                    ))
                } else {
                    bad(format!("entry {name}: deflate stream: {e}"))
                }
            })?,
            m => {
                return Err(bad(format!(
                    "entry {name} uses zip compression method {m} (only stored and deflate are read)"
                )));
            }
        };
        if data.len() != usize_ {
            return Err(bad(format!(
                "entry {name}: size {} != {usize_}",
                data.len()
            )));
        }
        if crc32fast::hash(&data) != crc {
            return Err(bad(format!("entry {name}: CRC mismatch (corrupt archive)")));
        }
        out.push((name, data));
    }
    Ok(out)
}

/// Reads a `.npz` archive: its arrays by name (the `.npy` suffix removed).
pub fn read_npz(path: &Path) -> Result<Vec<(String, NdArray)>, FileError> {
    let bytes = read_bytes(path)?;
    let mut out = Vec::new();
    for (name, data) in read_zip(&bytes, path)? {
        let key = name.strip_suffix(".npy").unwrap_or(&name).to_string();
        let entry_path = path.join(&name);
        match parse_npy(&data, &entry_path)? {
            NpyContent::Array(a) => out.push((key, a)),
            NpyContent::Object(_) => {
                return Err(FileError::invalid(
                    &entry_path,
                    "object arrays inside .npz are not supported",
                ));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_and_pickle_round_trip() {
        let a = NdArray::new(vec![2, 3], vec![1.0, -2.5, 3.0, 4.0, 5.0, 1e-9]);
        let p = Path::new("x.npy");
        assert_eq!(
            parse_npy(&npy_bytes(&a), p).unwrap(),
            NpyContent::Array(a.clone())
        );
        let v = PyValue::Dict(vec![
            (
                PyValue::Str("K".into()),
                PyValue::List(vec![PyValue::Array(a.clone())]),
            ),
            (PyValue::Str("n".into()), PyValue::Int(-7)),
            (PyValue::Str("f".into()), PyValue::Float(0.25)),
        ]);
        let NpyContent::Object(back) = parse_npy(&npy_object_bytes(&v), p).unwrap() else {
            panic!("not an object")
        };
        let PyValue::ObjectArray(shape, items) = back else {
            panic!("not an object array")
        };
        assert!(shape.is_empty());
        assert_eq!(items[0], v);
    }

    #[test]
    fn fortran_order_is_converted() {
        assert_eq!(
            to_c_order(&[2, 3], vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]),
            vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
    }

    #[test]
    fn bad_npy_names_the_problem() {
        let p = Path::new("bad.npy");
        let e = parse_npy(b"hello world", p).unwrap_err().to_string();
        assert!(e.contains("bad.npy") && e.contains("magic"), "{e}");
        let mut b = npy_bytes(&NdArray::new(vec![4], vec![1.0; 4]));
        b.truncate(b.len() - 3);
        let e = parse_npy(&b, p).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = parse_pickle(&[
            0x80, 3, b'c', b'o', b's', b'\n', b's', b'y', b's', b't', b'e', b'm', b'\n', b')',
            b'R', b'.',
        ])
        .unwrap_err();
        assert!(e.contains("os.system"), "{e}");
    }
}
