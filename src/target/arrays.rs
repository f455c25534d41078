//! Numeric 2-D arrays in and out: NPY (and NPZ members) through `npyz`, CSV through `csv`.
//!
//! One orientation holds for every array eoshape reads or writes as an array: **row 0 is the
//! $y = 0$ edge** and column 0 the $x = 0$ edge (the convention of FITS, poppy and
//! `imshow(origin="lower")`). Images are the exception: their first row is the top. Arrays
//! stored the other way are read with `flip_y`.
//!
//! An array is refused, with one line, when it is not 2-D, when its dtype is not a real
//! number (float or integer), when it holds a non-finite value, or when it would need more
//! memory than the machine has.

use std::io::Read;
use std::path::Path;

use crate::error::{invalid, io_err, Error, Result};

/// A dense 2-D array, row-major, row 0 first as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Array2 {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Values, row-major.
    pub values: Vec<f64>,
}

impl Array2 {
    /// An array of `rows` x `cols` values; refuses a size mismatch, an empty shape and
    /// non-finite values.
    pub fn new(rows: usize, cols: usize, values: Vec<f64>) -> Result<Array2> {
        if rows == 0 || cols == 0 || rows.checked_mul(cols) != Some(values.len()) {
            return Err(invalid(format!(
                "an array needs rows x cols values and at least one of each (got {rows} x {cols} with {} values)",
                values.len()
            )));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "array value at row {}, column {} is not finite ({})",
                i / cols,
                i % cols,
                values[i]
            )));
        }
        Ok(Array2 { rows, cols, values })
    }

    /// The rows in the opposite order.
    #[must_use]
    pub fn flipped_rows(&self) -> Array2 {
        let values = self
            .values
            .chunks(self.cols)
            .rev()
            .flatten()
            .copied()
            .collect();
        Array2 {
            rows: self.rows,
            cols: self.cols,
            values,
        }
    }

    /// The NPY file (`<f8`, C order) of this array.
    pub fn npy(&self) -> Result<Vec<u8>> {
        npy_bytes(self.rows, self.cols, &self.values)
    }
}

/// Whether `path` names an array file (by its extension: `.npy`, `.npz`, `.csv`), with an
/// optional `:name` after `.npz` for one member.
#[expect(
    clippy::case_sensitive_file_extension_comparisons,
    reason = "the name is lower-cased first"
)]
pub fn is_array_path(spec: &str) -> bool {
    let lower = spec.to_ascii_lowercase();
    lower.ends_with(".npy")
        || lower.ends_with(".csv")
        || lower.ends_with(".npz")
        || lower.rsplit_once(".npz:").is_some()
}

/// Reads a 2-D array: `file.npy`, `file.npz` (its only array) or `file.npz:name`, or a CSV
/// of numbers (no header; commas, optional spaces).
#[expect(
    clippy::case_sensitive_file_extension_comparisons,
    reason = "the name is lower-cased first"
)]
pub fn read_array(spec: &str) -> Result<Array2> {
    let lower = spec.to_ascii_lowercase();
    // `file.npz:name` names a member, unless the whole spec is a file (a folder or file
    // name may hold ".npz:" itself)
    if let Some(at) = lower.rfind(".npz:").filter(|_| !Path::new(spec).exists()) {
        let (path, name) = (&spec[..at + 4], &spec[at + 5..]);
        return read_npz(Path::new(path), Some(name));
    }
    let path = Path::new(spec);
    if lower.ends_with(".npz") {
        read_npz(path, None)
    } else if lower.ends_with(".npy") {
        let file = std::fs::File::open(path)
            .map_err(|e| io_err(format!("cannot open {}", path.display()), e))?;
        let len = file.metadata().map_or(0, |m| m.len());
        read_npy(std::io::BufReader::new(file), len, path)
    } else if lower.ends_with(".csv") {
        read_csv(path)
    } else {
        Err(invalid(format!(
            "{} is not an array file (.npy, .npz or .csv)",
            path.display()
        )))
    }
}

fn parse_err(path: &Path, reason: impl Into<String>) -> Error {
    crate::error::parse_error(path, reason.into())
}

/// The largest NPY header read (numpy writes a few hundred bytes; a header declaring more
/// is refused before it is read).
const NPY_HEADER_MAX: u64 = 1 << 20;

/// Checks the NPY preamble (magic, version, header length) in `reader` against `file_len`
/// and [`NPY_HEADER_MAX`] before the header is read, and gives the stream back whole.
fn checked_npy_stream(mut reader: impl Read, file_len: u64, path: &Path) -> Result<impl Read> {
    let mut head = [0u8; 12];
    let mut got = 0;
    while got < head.len() {
        match reader.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(parse_err(path, e.to_string())),
        }
    }
    if got < 10 || &head[..6] != b"\x93NUMPY" {
        return Err(parse_err(path, "not an NPY file (no \\x93NUMPY magic)"));
    }
    let (header_len, preamble) = match head[6] {
        1 => (u64::from(u16::from_le_bytes([head[8], head[9]])), 10),
        2 | 3 if got == 12 => (
            u64::from(u32::from_le_bytes([head[8], head[9], head[10], head[11]])),
            12,
        ),
        v => {
            return Err(parse_err(
                path,
                format!("NPY version {v} is not read (1, 2 or 3)"),
            ))
        }
    };
    if header_len > NPY_HEADER_MAX || (file_len > 0 && header_len + preamble > file_len) {
        return Err(parse_err(
            path,
            format!(
                "its NPY header declares {header_len} bytes, more than the file or a header holds"
            ),
        ));
    }
    Ok(std::io::Cursor::new(head[..got].to_vec()).chain(reader))
}

/// Reads one NPY stream of at most `file_len` bytes (0 = unknown).
fn read_npy(reader: impl Read, file_len: u64, path: &Path) -> Result<Array2> {
    use npyz::TypeChar;
    let reader = checked_npy_stream(reader, file_len, path)?;
    let npy = npyz::NpyFile::new(reader).map_err(|e| parse_err(path, e.to_string()))?;
    let shape = npy.shape().to_vec();
    let [rows, cols] = shape[..] else {
        return Err(parse_err(
            path,
            format!(
                "a target array must be 2-D (got shape {shape:?}); save it with np.save(path, a) where a.ndim == 2"
            ),
        ));
    };
    let (rows, cols) = (
        usize::try_from(rows).unwrap_or(usize::MAX),
        usize::try_from(cols).unwrap_or(usize::MAX),
    );
    let count = rows.checked_mul(cols).filter(|&n| n > 0).ok_or_else(|| {
        parse_err(
            path,
            format!("array shape {rows} x {cols} is empty or too large"),
        )
    })?;
    let npyz::DType::Plain(ts) = npy.dtype() else {
        return Err(parse_err(
            path,
            "structured arrays are not read: give a plain float array",
        ));
    };
    let item = ts.num_bytes().unwrap_or(0);
    if !matches!(
        ts.type_char(),
        TypeChar::Float | TypeChar::Int | TypeChar::Uint
    ) || !matches!(item, 1 | 2 | 4 | 8)
        || (ts.type_char() == TypeChar::Float && item < 4)
    {
        return Err(parse_err(
            path,
            format!(
                "array dtype {ts} is not a real number: give float64 (or float32, or integers)"
            ),
        ));
    }
    // the data must be in the file before anything is allocated for it
    if file_len > 0 && (count as u64).saturating_mul(item as u64) > file_len {
        return Err(parse_err(
            path,
            format!("the file is shorter than its {rows} x {cols} array"),
        ));
    }
    // the values read, the copy that puts the top row first and the target's own pixels
    // (measured: 26 bytes a value at its peak for a 3000 x 3000 float64 array)
    crate::resources::ensure_fits(
        "array values",
        count,
        &|n| 32.0 * n as f64,
        "reading the array",
    )?;
    let fortran = npy.order() == npyz::Order::Fortran;
    let read = |e: std::io::Error| parse_err(path, e.to_string());
    let values: Vec<f64> = match (ts.type_char(), item) {
        (TypeChar::Float, 8) => npy.into_vec::<f64>().map_err(read)?,
        (TypeChar::Float, _) => to_f64(npy.into_vec::<f32>().map_err(read)?),
        (TypeChar::Int, 1) => to_f64(npy.into_vec::<i8>().map_err(read)?),
        (TypeChar::Int, 2) => to_f64(npy.into_vec::<i16>().map_err(read)?),
        (TypeChar::Int, 4) => to_f64(npy.into_vec::<i32>().map_err(read)?),
        (TypeChar::Int, _) => npy
            .into_vec::<i64>()
            .map_err(read)?
            .into_iter()
            .map(|v| v as f64)
            .collect(),
        (_, 1) => to_f64(npy.into_vec::<u8>().map_err(read)?),
        (_, 2) => to_f64(npy.into_vec::<u16>().map_err(read)?),
        (_, 4) => to_f64(npy.into_vec::<u32>().map_err(read)?),
        _ => npy
            .into_vec::<u64>()
            .map_err(read)?
            .into_iter()
            .map(|v| v as f64)
            .collect(),
    };
    if values.len() != count {
        return Err(parse_err(
            path,
            format!("expected {count} values, read {}", values.len()),
        ));
    }
    let values = if fortran {
        // column-major storage: element (r, c) at c * rows + r
        (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (r, c)))
            .map(|(r, c)| values[c * rows + r])
            .collect()
    } else {
        values
    };
    Array2::new(rows, cols, values).map_err(|e| parse_err(path, e.to_string()))
}

fn to_f64<T: Into<f64>>(v: Vec<T>) -> Vec<f64> {
    v.into_iter().map(Into::into).collect()
}

fn read_npz(path: &Path, name: Option<&str>) -> Result<Array2> {
    let file = std::fs::File::open(path)
        .map_err(|e| io_err(format!("cannot open {}", path.display()), e))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| parse_err(path, format!("not an NPZ archive: {e}")))?;
    let members: Vec<String> = zip
        .file_names()
        .filter_map(|n| n.strip_suffix(".npy"))
        .map(str::to_string)
        .collect();
    let member = match name {
        Some(n) if members.iter().any(|m| m == n) => n.to_string(),
        Some(n) => {
            return Err(parse_err(
                path,
                format!(
                    "no array '{n}' in the archive (it has: {})",
                    members.join(", ")
                ),
            ))
        }
        None if members.len() == 1 => members[0].clone(),
        None => {
            return Err(parse_err(
                path,
                format!(
                    "the archive holds {} arrays ({}): name one as {}:NAME",
                    members.len(),
                    members.join(", "),
                    path.display()
                ),
            ))
        }
    };
    let entry = zip
        .by_name(&format!("{member}.npy"))
        .map_err(|e| parse_err(path, e.to_string()))?;
    let len = entry.size();
    read_npy(entry, len, path)
}

fn read_csv(path: &Path) -> Result<Array2> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .flexible(true)
        .from_path(path)
        .map_err(|e| parse_err(path, e.to_string()))?;
    let mut values = Vec::new();
    let mut cols = 0;
    let mut rows = 0;
    for (r, record) in reader.records().enumerate() {
        let record = record.map_err(|e| parse_err(path, e.to_string()))?;
        if r == 0 {
            cols = record.len();
        }
        if record.len() != cols {
            return Err(parse_err(
                path,
                format!(
                    "row {} has {} values, row 1 has {cols}",
                    r + 1,
                    record.len()
                ),
            ));
        }
        for (c, field) in record.iter().enumerate() {
            let v: f64 = field.parse().map_err(|_| {
                parse_err(
                    path,
                    format!("row {}, column {}: '{field}' is not a number", r + 1, c + 1),
                )
            })?;
            values.push(v);
        }
        rows += 1;
    }
    Array2::new(rows, cols, values).map_err(|e| parse_err(path, e.to_string()))
}

/// The NPY bytes (`<f8`, C order) of a `rows` x `cols` array.
pub(crate) fn npy_bytes(rows: usize, cols: usize, values: &[f64]) -> Result<Vec<u8>> {
    npy_rows(rows, cols, values.chunks(cols.max(1)))
}

/// The NPY bytes of the rows `data` gives, in order (npyz writes the header; the values
/// are copied in bulk, twice as fast as one write per element at 4097²).
pub(crate) fn npy_rows<'a>(
    rows: usize,
    cols: usize,
    data: impl Iterator<Item = &'a [f64]>,
) -> Result<Vec<u8>> {
    use npyz::WriterBuilder;
    let mut out = Vec::with_capacity(128 + 8 * rows * cols);
    npyz::WriteOptions::new_header_only()
        .dtype(npyz::DType::Plain("<f8".parse().map_err(|_| {
            Error::Invalid("cannot encode an NPY array: dtype".into())
        })?))
        .shape(&[rows as u64, cols as u64])
        .writer(&mut out)
        .write_header_only()
        .map_err(|e| crate::error::encode_error("an NPY array", e))?;
    let mut count = 0;
    for row in data {
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
        count += row.len();
    }
    if count != rows * cols {
        return Err(Error::Invalid(format!(
            "cannot encode an NPY array: {count} values for {rows} x {cols}"
        )));
    }
    Ok(out)
}

/// A grid of `nx` x `ny` values indexed `[q * nx + p]` (q = 0 at y = 0) as an NPY array of
/// shape (ny, nx), row 0 at y = 0.
#[cfg(feature = "io")]
pub(crate) fn grid_npy(nx: usize, ny: usize, values: &[f64]) -> Result<Vec<u8>> {
    npy_bytes(ny, nx, values)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An NPY version-1 file with this header dictionary and data, written by hand.
    fn raw_npy(header: &str, data: &[u8]) -> Vec<u8> {
        let mut h = header.to_string();
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(h.len() as u16).to_le_bytes());
        out.extend_from_slice(h.as_bytes());
        out.extend_from_slice(data);
        out
    }

    #[test]
    fn npy_round_trip_is_exact() {
        let values: Vec<f64> = (0..12).map(|i| (i as f64 - 5.5) * 0.1f64.powi(i)).collect();
        let bytes = npy_bytes(3, 4, &values).unwrap();
        let back = read_npy(&bytes[..], bytes.len() as u64, Path::new("mem")).unwrap();
        assert_eq!(back, Array2::new(3, 4, values).unwrap());
    }

    #[test]
    fn npy_header_is_numpys() {
        let bytes = npy_bytes(2, 3, &[0.0; 6]).unwrap();
        assert_eq!(&bytes[..6], b"\x93NUMPY");
        let header = String::from_utf8_lossy(&bytes[10..]);
        assert!(header.contains("'descr': '<f8'"), "{header}");
        // npyz writes the tuple with a trailing comma, "(2, 3, )", which numpy reads
        assert!(header.contains("'shape': (2, 3"), "{header}");
        assert!(header.contains("'fortran_order': False"), "{header}");
        // the data starts on a 64-byte boundary, as numpy writes it
        assert_eq!((bytes.len() - 6 * 8) % 64, 0);
    }

    #[test]
    fn wrong_rank_and_dtype_are_refused() {
        let one_d = {
            use npyz::WriterBuilder;
            let mut out = Vec::new();
            let mut w = npyz::WriteOptions::<f64>::new()
                .default_dtype()
                .shape(&[3])
                .writer(&mut out)
                .begin_nd()
                .unwrap();
            w.extend([1.0, 2.0, 3.0]).unwrap();
            w.finish().unwrap();
            out
        };
        let e = read_npy(&one_d[..], 0, Path::new("a.npy")).unwrap_err();
        assert!(e.to_string().contains("must be 2-D"), "{e}");
        let complex = raw_npy(
            "{'descr': '<c16', 'fortran_order': False, 'shape': (1, 1), }",
            &[0u8; 16],
        );
        let e = read_npy(&complex[..], 0, Path::new("c.npy")).unwrap_err();
        assert!(e.to_string().contains("not a real number"), "{e}");
    }

    #[test]
    fn fortran_order_is_transposed_on_read() {
        // column-major 2 x 3: [[1, 2, 3], [4, 5, 6]] stored as 1 4 2 5 3 6
        let data: Vec<u8> = [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let out = raw_npy(
            "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }",
            &data,
        );
        let a = read_npy(&out[..], 0, Path::new("f.npy")).unwrap();
        assert_eq!(a.values, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn truncated_data_is_refused_before_allocation() {
        let bytes = npy_bytes(1000, 1000, &vec![1.0; 1_000_000]).unwrap();
        let cut = &bytes[..4096];
        let e = read_npy(cut, cut.len() as u64, Path::new("t.npy")).unwrap_err();
        assert!(e.to_string().contains("shorter"), "{e}");
    }
}
