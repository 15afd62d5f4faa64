//! `.npz` / `.npy` files read into [`NdArray`]s of any numeric, string or **object** dtype.
//!
//! `ndarray-npy` reads numeric arrays only; the DIP network files (`imu_own_*.npz`) store one
//! sequence per element of object arrays, which `numpy.save` writes as a pickle after the npy
//! header. Those pickles go through the safe reader ([`super::pickle`]) with only the numpy
//! globals allowed.
//!
//! Errors name the file and the key: a missing or malformed entry is [`DataError::Key`]; not a
//! zip archive, a truncated archive or a corrupt entry is [`DataError::Invalid`].

use crate::formats::pickle::{self, ArrayData, Dtype, NdArray, PyValue};
use crate::{DataError, Result};
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

/// Largest entry (uncompressed) read from an npz, bytes ([`crate::limits::MAX_NPZ_ENTRY_BYTES`]).
pub const MAX_ENTRY_BYTES: u64 = crate::limits::MAX_NPZ_ENTRY_BYTES;

/// An open npz archive (read into memory).
pub struct Npz {
    path: PathBuf,
    zip: zip::ZipArchive<Cursor<Vec<u8>>>,
    keys: Vec<String>,
}

impl std::fmt::Debug for Npz {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Npz")
            .field("path", &self.path)
            .field("keys", &self.keys)
            .finish()
    }
}

impl Npz {
    /// Opens `path`; the keys are the entry names without `.npy`.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = crate::limits::read_file(path, crate::limits::MAX_INPUT_FILE_BYTES)?;
        Self::from_bytes(path, bytes)
    }

    /// An archive already in memory; `path` names it in messages.
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self> {
        let zip = zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| {
            DataError::invalid(path, format!("not an npz (zip) archive or truncated: {e}"))
        })?;
        let keys = zip
            .file_names()
            .map(|n| n.strip_suffix(".npy").unwrap_or(n).to_string())
            .collect();
        Ok(Npz {
            path: path.to_path_buf(),
            zip,
            keys,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The keys (entry names without `.npy`), in archive order.
    pub fn keys(&self) -> &[String] {
        &self.keys
    }

    /// Whether `key` is present.
    pub fn has(&self, key: &str) -> bool {
        self.keys.iter().any(|k| k == key)
    }

    /// A key error on this file.
    pub fn key_err(&self, key: &str, msg: impl Into<String>) -> DataError {
        DataError::Key {
            path: self.path.clone(),
            key: key.to_string(),
            msg: msg.into(),
        }
    }

    /// Reads entry `key` (`key.npy`).
    pub fn array(&mut self, key: &str) -> Result<NdArray> {
        if !self.has(key) {
            return Err(self.key_err(key, format!("missing (keys: [{}])", self.keys.join(", "))));
        }
        let name = if self.zip.file_names().any(|n| n == key) {
            key.to_string()
        } else {
            format!("{key}.npy")
        };
        let path = self.path.clone();
        let mut entry = self
            .zip
            .by_name(&name)
            .map_err(|e| DataError::invalid(&path, format!("npz entry `{key}`: {e}")))?;
        // The declared size is checked, but not trusted: the read itself stops one byte past
        // the limit (a deflate bomb, or a size that lies), and the buffer grows with the bytes
        // that really arrive.
        let limit = crate::limits::byte_limit(MAX_ENTRY_BYTES);
        let what = format!("npz entry `{key}` (uncompressed)");
        if entry.size() > limit {
            return Err(crate::limits::too_large(&path, &what, limit));
        }
        let mut buf = Vec::with_capacity((entry.size() as usize).min(1 << 26));
        entry
            .by_ref()
            .take(limit + 1)
            .read_to_end(&mut buf)
            .map_err(|e| {
                DataError::invalid(
                    &path,
                    format!("npz entry `{key}` truncated or corrupt: {e}"),
                )
            })?;
        if buf.len() as u64 > limit {
            return Err(crate::limits::too_large(&path, &what, limit));
        }
        drop(entry);
        parse_npy(&buf).map_err(|msg| self.key_err(key, msg))
    }

    /// Reads entry `key` as numbers: `(shape, values in C order)`.
    pub fn numbers(&mut self, key: &str) -> Result<(Vec<usize>, Vec<f64>)> {
        let a = self.array(key)?;
        let v = a.to_f64().map_err(|m| self.key_err(key, m))?;
        Ok((a.shape, v))
    }
}

/// Parses a `.npy` file (format 1.0, 2.0 or 3.0). Object arrays are unpickled safely.
pub fn parse_npy(b: &[u8]) -> std::result::Result<NdArray, String> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err("not an .npy array (bad magic) or truncated".into());
    }
    let (hlen, start) = match b[6] {
        1 => (usize::from(u16::from_le_bytes([b[8], b[9]])), 10),
        2 | 3 => {
            if b.len() < 12 {
                return Err("truncated .npy header".into());
            }
            (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
        }
        v => return Err(format!(".npy format version {v} is not known")),
    };
    let header = b.get(start..start + hlen).ok_or("truncated .npy header")?;
    let header = String::from_utf8_lossy(header);
    let (descr, fortran_order, shape) = parse_header(&header)?;
    let data = &b[start + hlen..];
    let dtype = Dtype::parse(&descr).ok_or_else(|| format!("dtype `{descr}` is not supported"))?;
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or("shape overflows")?;
    if dtype.kind == 'O' {
        let v = pickle::load(data).map_err(|e| format!("object array: {e}"))?;
        let PyValue::Array(a) = v else {
            return Err(format!("object array pickle holds a {}", v.type_name()));
        };
        if a.shape != shape || !matches!(a.data, ArrayData::Objects(_)) {
            return Err(format!(
                "object array pickle has shape {:?} and dtype {}, the header says {shape:?} |O",
                a.shape,
                a.dtype.descr()
            ));
        }
        return Ok(a);
    }
    let want = n.checked_mul(dtype.itemsize).ok_or("size overflows")?;
    if data.len() != want {
        return Err(format!(
            "{} data bytes for shape {shape:?} of {descr} ({want} expected): truncated or corrupt",
            data.len()
        ));
    }
    Ok(NdArray {
        shape,
        dtype,
        fortran_order,
        data: ArrayData::Raw(data.to_vec()),
    })
}

/// `{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }` → its three values.
fn parse_header(h: &str) -> std::result::Result<(String, bool, Vec<usize>), String> {
    let field = |name: &str| -> std::result::Result<&str, String> {
        let k = h
            .find(&format!("'{name}'"))
            .or_else(|| h.find(&format!("\"{name}\"")))
            .ok_or_else(|| format!(".npy header has no `{name}`: {h}"))?;
        let rest = &h[k + name.len() + 2..];
        let colon = rest.find(':').ok_or("bad .npy header")?;
        Ok(rest[colon + 1..].trim_start())
    };
    let d = field("descr")?;
    let q = d.chars().next().ok_or("bad descr")?;
    if q != '\'' && q != '"' {
        return Err(format!(
            "structured dtype `{}` is not supported",
            d.split('}').next().unwrap_or(d)
        ));
    }
    let end = d[1..].find(q).ok_or("bad descr")?;
    let descr = d[1..1 + end].to_string();
    let f = field("fortran_order")?;
    let fortran = if f.starts_with("True") {
        true
    } else if f.starts_with("False") {
        false
    } else {
        return Err("bad fortran_order".into());
    };
    let s = field("shape")?;
    let close = s.find(')').ok_or("bad shape")?;
    let inner = s.get(1..close).ok_or("bad shape")?;
    let shape = inner
        .split(',')
        .map(|t| t.trim().trim_end_matches('L'))
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<usize>()
                .map_err(|_| format!("bad shape entry `{t}`"))
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok((descr, fortran, shape))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers() {
        let (d, f, s) =
            parse_header("{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }").unwrap();
        assert_eq!((d.as_str(), f, s), ("<f8", false, vec![3, 4]));
        let (_, f, s) =
            parse_header("{'descr': '|O', 'fortran_order': True, 'shape': (5L,), }").unwrap();
        assert_eq!((f, s), (true, vec![5]));
        let (_, _, s) =
            parse_header("{'descr': '<i8', 'fortran_order': False, 'shape': (), }").unwrap();
        assert!(s.is_empty());
        assert!(
            parse_header("{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (2,), }")
                .is_err()
        );
    }
}
