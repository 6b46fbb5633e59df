//! Writing NumPy files (feature `test-support`): `.npy` arrays (`<f8`), pickled object
//! arrays, and stored `.npz` archives, all files `numpy` loads; the tests use them to
//! write fixture datasets.

use super::{NdArray, PyValue};
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::write_bytes_atomic;

fn npy_header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let shape_text = match shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((h.len() as u16).to_le_bytes());
    out.extend(h.as_bytes());
    out
}

/// Encodes an array as `.npy` bytes (`<f8`, C order).
pub fn npy_bytes(array: &NdArray) -> Vec<u8> {
    let mut out = npy_header("<f8", &array.shape);
    for v in &array.data {
        out.extend(v.to_le_bytes());
    }
    out
}

/// Encodes a pickled object as `.npy` bytes: a 0-d object array holding `value`, as
/// `np.save(path, value, allow_pickle=True)` writes it (`np.load(...).item()` gives it back).
pub fn npy_object_bytes(value: &PyValue) -> Vec<u8> {
    let mut out = npy_header("|O", &[]);
    out.extend(pickle_bytes(&PyValue::ObjectArray(
        vec![],
        vec![value.clone()],
    )));
    out
}

/// Writes an array as `.npy` (`<f8`), atomically.
pub fn write_npy(path: &Path, array: &NdArray) -> Result<(), FileError> {
    write_bytes_atomic(path, &npy_bytes(array))
}

/// Writes a pickled object `.npy` (see [`npy_object_bytes`]), atomically.
pub fn write_npy_object(path: &Path, value: &PyValue) -> Result<(), FileError> {
    write_bytes_atomic(path, &npy_object_bytes(value))
}

// ---------------------------------------------------------------------------------
// Pickle

fn put_str(out: &mut Vec<u8>, s: &str) {
    if s.len() < 256 {
        out.push(0x8c);
        out.push(s.len() as u8);
    } else {
        out.push(b'X');
        out.extend((s.len() as u32).to_le_bytes());
    }
    out.extend(s.as_bytes());
}

fn put_global(out: &mut Vec<u8>, module: &str, name: &str) {
    out.push(b'c');
    out.extend(module.as_bytes());
    out.push(b'\n');
    out.extend(name.as_bytes());
    out.push(b'\n');
}

fn put_dtype(out: &mut Vec<u8>, descr: &str, order: &str) {
    put_global(out, "numpy", "dtype");
    put_str(out, descr);
    out.extend([0x89, 0x88, 0x87, b'R', b'(', b'K', 3]);
    put_str(out, order);
    out.extend([b'N', b'N', b'N']);
    out.push(b'J');
    out.extend((-1i32).to_le_bytes());
    out.push(b'J');
    out.extend((-1i32).to_le_bytes());
    out.push(b'K');
    out.push(if descr == "O8" { 63 } else { 0 });
    out.extend([b't', b'b']);
}

fn put_shape(out: &mut Vec<u8>, shape: &[usize]) {
    out.push(b'(');
    for &s in shape {
        out.push(b'J');
        out.extend((s as i32).to_le_bytes());
    }
    out.push(b't');
}

fn put_reconstruct(out: &mut Vec<u8>) {
    put_global(out, "numpy.core.multiarray", "_reconstruct");
    put_global(out, "numpy", "ndarray");
    out.extend([b'K', 0, 0x85, b'C', 1, b'b', 0x87, b'R']);
}

fn put_value(out: &mut Vec<u8>, v: &PyValue) {
    match v {
        PyValue::None | PyValue::Global(..) | PyValue::PendingArray | PyValue::Dtype(_) => {
            out.push(b'N')
        }
        PyValue::Bool(b) => out.push(if *b { 0x88 } else { 0x89 }),
        PyValue::Int(i) => {
            if let Ok(i) = i32::try_from(*i) {
                out.push(b'J');
                out.extend(i.to_le_bytes());
            } else {
                out.extend([0x8a, 8]);
                out.extend(i.to_le_bytes());
            }
        }
        PyValue::Float(f) => {
            out.push(b'G');
            out.extend(f.to_be_bytes());
        }
        PyValue::Str(s) => put_str(out, s),
        PyValue::Bytes(b) => {
            out.push(b'B');
            out.extend((b.len() as u32).to_le_bytes());
            out.extend(b);
        }
        PyValue::List(items) => {
            out.extend([b']', b'(']);
            items.iter().for_each(|x| put_value(out, x));
            out.push(b'e');
        }
        PyValue::Tuple(items) => {
            out.push(b'(');
            items.iter().for_each(|x| put_value(out, x));
            out.push(b't');
        }
        PyValue::Dict(items) => {
            out.extend([b'}', b'(']);
            for (k, x) in items {
                put_value(out, k);
                put_value(out, x);
            }
            out.push(b'u');
        }
        PyValue::Array(a) => {
            put_reconstruct(out);
            out.extend([b'(', b'K', 1]);
            put_shape(out, &a.shape);
            put_dtype(out, "f8", "<");
            out.push(0x89);
            let raw: Vec<u8> = a.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            put_value(out, &PyValue::Bytes(raw));
            out.extend([b't', b'b']);
        }
        PyValue::ObjectArray(shape, items) => {
            put_reconstruct(out);
            out.extend([b'(', b'K', 1]);
            put_shape(out, shape);
            put_dtype(out, "O8", "|");
            out.push(0x89);
            put_value(out, &PyValue::List(items.clone()));
            out.extend([b't', b'b']);
        }
    }
}

/// Encodes a value as a protocol-3 pickle that numpy and Python read back (arrays as
/// `numpy.core.multiarray._reconstruct` of float64).
pub fn pickle_bytes(v: &PyValue) -> Vec<u8> {
    let mut out = vec![0x80, 3];
    put_value(&mut out, v);
    out.push(b'.');
    out
}

// ---------------------------------------------------------------------------------
// npz

/// Writes arrays as an uncompressed `.npz` (like `np.savez`), atomically.
pub fn write_npz(path: &Path, arrays: &[(String, NdArray)]) -> Result<(), FileError> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, a) in arrays {
        let data = npy_bytes(a);
        let fname = format!("{name}.npy");
        let crc = crc32fast::hash(&data);
        let offset = out.len() as u32;
        let header = |sig: &[u8], central: bool| {
            let mut h = sig.to_vec();
            if central {
                h.extend(20u16.to_le_bytes());
            }
            h.extend(20u16.to_le_bytes()); // version needed
            h.extend(0u16.to_le_bytes()); // flags
            h.extend(0u16.to_le_bytes()); // stored
            h.extend([0, 0, 0x21, 0]); // time, date (1980-01-01)
            h.extend(crc.to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((fname.len() as u16).to_le_bytes());
            h.extend(0u16.to_le_bytes()); // extra
            if central {
                h.extend([0u8; 6]); // comment len, disk, internal attrs
                h.extend(0u32.to_le_bytes()); // external attrs
                h.extend(offset.to_le_bytes());
            }
            h.extend(fname.as_bytes());
            h
        };
        out.extend(header(b"PK\x03\x04", false));
        out.extend(&data);
        central.extend(header(b"PK\x01\x02", true));
    }
    let cd_offset = out.len() as u32;
    let cd_len = central.len() as u32;
    out.extend(central);
    out.extend(b"PK\x05\x06");
    out.extend([0u8; 4]);
    out.extend((arrays.len() as u16).to_le_bytes());
    out.extend((arrays.len() as u16).to_le_bytes());
    out.extend(cd_len.to_le_bytes());
    out.extend(cd_offset.to_le_bytes());
    out.extend(0u16.to_le_bytes());
    write_bytes_atomic(path, &out)
}
