//! NumPy `.npy` files (format version 1.0) of f64 and bool arrays, C order: what
//! `rehab-sim chart --format npy` writes so that `numpy.load` reads a chart in milliseconds
//! where a CSV takes seconds to write and to parse.
//!
//! The format: the magic `\x93NUMPY`, version 1.0, a little-endian u16 header length, then a
//! Python-literal header `{'descr': ..., 'fortran_order': False, 'shape': (...), }` padded
//! with spaces to a multiple of 64 bytes and ended by `\n`, then the raw data
//! (<https://numpy.org/doc/stable/reference/generated/numpy.lib.format.html>).

use std::io::{self, Write};
use std::path::Path;

/// The header of an array of dtype `descr` and `shape`, padded to 64 bytes.
fn header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // magic (6) + version (2) + length (2) + dict + '\n' is a multiple of 64
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    // at most a few hundred bytes: the dimensions are usize digits
    #[allow(clippy::cast_possible_truncation)]
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Write `data` (C order, `shape.iter().product()` values) as `<f8`.
///
/// # Errors
/// The file's, or `InvalidInput` when the data does not fill the shape.
pub fn write_f64(path: &Path, shape: &[usize], data: &[f64]) -> io::Result<()> {
    let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
    write(path, "<f8", shape, data.len(), &bytes)
}

/// Write `data` (C order) as numpy booleans (`|b1`, one byte each).
///
/// # Errors
/// As [`write_f64`].
pub fn write_bool(path: &Path, shape: &[usize], data: &[bool]) -> io::Result<()> {
    let bytes: Vec<u8> = data.iter().map(|&b| u8::from(b)).collect();
    write(path, "|b1", shape, data.len(), &bytes)
}

fn write(path: &Path, descr: &str, shape: &[usize], n: usize, bytes: &[u8]) -> io::Result<()> {
    if shape.iter().product::<usize>() != n {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{n} values do not fill the shape {shape:?}"),
        ));
    }
    let mut f = io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(&header(descr, shape))?;
    f.write_all(bytes)?;
    f.flush()
}

#[cfg(test)]
mod tests {
    use super::header;

    #[test]
    fn the_header_is_numpys_and_aligned() {
        let h = header("<f8", &[3, 4]);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(h.len() % 64, 0);
        let len = usize::from(u16::from_le_bytes([h[8], h[9]]));
        assert_eq!(len, h.len() - 10);
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(text.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }"));
        assert!(text.ends_with('\n'));
        assert!(std::str::from_utf8(&header("|b1", &[7])[10..])
            .unwrap()
            .contains("'shape': (7,)"));
    }
}
