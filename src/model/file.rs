//! The facecap model file: a versioned, checksummed container of named little-endian arrays
//! plus a JSON metadata header, readable from any language (layout: docs/model-format.md).
//!
//! Every version keeps the first 12 bytes (magic, version) and the trailing CRC32 of all bytes
//! before it; the reader checks magic, checksum, then version, then every length against the
//! bytes actually present before anything is allocated from it.

use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The first 8 bytes of every model file.
pub const MAGIC: [u8; 8] = *b"FCAPMDL\0";
/// The version this code writes.
pub const FORMAT_VERSION: u32 = 1;
/// The versions this code reads.
pub const SUPPORTED_VERSIONS: &[u32] = &[1];

const MAX_KIND_LEN: usize = 256;
const MAX_NAME_LEN: usize = 1024;
const MAX_NDIM: usize = 8;
/// magic + version + kind length + metadata length + array count + CRC.
const MIN_FILE_LEN: usize = 8 + 4 + 4 + 8 + 8 + 4;

/// Element type of a stored array; the code is the byte stored in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    F32,
    F16,
    U32,
    U8,
}

impl DType {
    pub fn code(self) -> u8 {
        match self {
            DType::F32 => 0,
            DType::F16 => 1,
            DType::U32 => 2,
            DType::U8 => 3,
        }
    }

    pub fn from_code(code: u8) -> Option<DType> {
        match code {
            0 => Some(DType::F32),
            1 => Some(DType::F16),
            2 => Some(DType::U32),
            3 => Some(DType::U8),
            _ => None,
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 | DType::U32 => 4,
            DType::F16 => 2,
            DType::U8 => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "f32",
            DType::F16 => "f16",
            DType::U32 => "u32",
            DType::U8 => "u8",
        }
    }
}

struct PendingArray {
    name: String,
    dtype: DType,
    dims: Vec<usize>,
    data: Vec<u8>,
}

/// Collects arrays in memory, then writes the file in one go.
pub struct ModelFileWriter {
    kind: String,
    metadata: serde_json::Value,
    arrays: Vec<PendingArray>,
}

impl ModelFileWriter {
    /// `kind` names what the file holds ("sdm", "gsdm", "scdm", "face-model", ...).
    pub fn new(kind: &str, metadata: serde_json::Value) -> Self {
        ModelFileWriter {
            kind: kind.to_string(),
            metadata,
            arrays: Vec::new(),
        }
    }

    /// Store `data` (row-major, `shape` dims) as f32.
    pub fn add_f32(&mut self, name: &str, shape: &[usize], data: &[f32]) -> Result<&mut Self> {
        let bytes = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.push(name, DType::F32, shape, data.len(), bytes)
    }

    /// Store `data` as IEEE half floats (about 3 significant digits, range +-65504); it is
    /// read back as f32 by [`ModelFile::array_f32`].
    pub fn add_f16(&mut self, name: &str, shape: &[usize], data: &[f32]) -> Result<&mut Self> {
        let bytes = data
            .iter()
            .flat_map(|&v| half::f16::from_f32(v).to_le_bytes())
            .collect();
        self.push(name, DType::F16, shape, data.len(), bytes)
    }

    pub fn add_u32(&mut self, name: &str, shape: &[usize], data: &[u32]) -> Result<&mut Self> {
        let bytes = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.push(name, DType::U32, shape, data.len(), bytes)
    }

    pub fn add_u8(&mut self, name: &str, shape: &[usize], data: &[u8]) -> Result<&mut Self> {
        self.push(name, DType::U8, shape, data.len(), data.to_vec())
    }

    fn push(
        &mut self,
        name: &str,
        dtype: DType,
        shape: &[usize],
        len: usize,
        data: Vec<u8>,
    ) -> Result<&mut Self> {
        if name.is_empty() || name.len() > MAX_NAME_LEN {
            return Err(Error::invalid(
                "array name",
                format!("{name:?}"),
                format!("must be 1..={MAX_NAME_LEN} bytes"),
            ));
        }
        if self.arrays.iter().any(|a| a.name == name) {
            return Err(Error::invalid("array name", name, "added twice"));
        }
        if shape.len() > MAX_NDIM {
            return Err(Error::invalid(
                "array shape",
                format!("{name}: {shape:?}"),
                format!("at most {MAX_NDIM} dimensions"),
            ));
        }
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .unwrap_or(usize::MAX);
        if count != len {
            return Err(Error::Dimension {
                context: format!("model array `{name}` with shape {shape:?}"),
                expected: count,
                got: len,
            });
        }
        self.arrays.push(PendingArray {
            name: name.to_string(),
            dtype,
            dims: shape.to_vec(),
            data,
        });
        Ok(self)
    }

    /// The complete file contents.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        if self.kind.is_empty() || self.kind.len() > MAX_KIND_LEN {
            return Err(Error::invalid(
                "model kind",
                format!("{:?}", self.kind),
                format!("must be 1..={MAX_KIND_LEN} bytes"),
            ));
        }
        let meta = serde_json::to_vec(&self.metadata)
            .map_err(|e| Error::invalid("model metadata", "<json>", e.to_string()))?;
        let mut out = Vec::with_capacity(
            64 + meta.len() + self.arrays.iter().map(|a| a.data.len() + 128).sum::<usize>(),
        );
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(self.kind.len() as u32).to_le_bytes());
        out.extend_from_slice(self.kind.as_bytes());
        pad8(&mut out);
        out.extend_from_slice(&(meta.len() as u64).to_le_bytes());
        out.extend_from_slice(&meta);
        pad8(&mut out);
        out.extend_from_slice(&(self.arrays.len() as u64).to_le_bytes());
        for a in &self.arrays {
            out.extend_from_slice(&(a.name.len() as u32).to_le_bytes());
            out.push(a.dtype.code());
            out.push(a.dims.len() as u8);
            out.extend_from_slice(&[0, 0]);
            out.extend_from_slice(a.name.as_bytes());
            pad8(&mut out);
            for &d in &a.dims {
                out.extend_from_slice(&(d as u64).to_le_bytes());
            }
            out.extend_from_slice(&(a.data.len() as u64).to_le_bytes());
            out.extend_from_slice(&a.data);
            pad8(&mut out);
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    /// Write to `path` through [`crate::io::atomic`] (temporary file renamed into place, stale
    /// temporaries of interrupted writes removed), so a reader never sees a half-written model.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes()?;
        crate::io::atomic::write_atomic_bytes(path, &bytes)
    }
}

fn pad8(out: &mut Vec<u8>) {
    while !out.len().is_multiple_of(8) {
        out.push(0);
    }
}

/// One array as found in a file: where its bytes are.
#[derive(Clone, Debug)]
struct ArrayEntry {
    name: String,
    dtype: DType,
    dims: Vec<usize>,
    start: usize,
    len: usize,
}

/// A model file read and fully validated.
#[derive(Clone, Debug)]
pub struct ModelFile {
    path: PathBuf,
    version: u32,
    kind: String,
    metadata: serde_json::Value,
    bytes: Vec<u8>,
    arrays: Vec<ArrayEntry>,
}

/// Bounds-checked little-endian reads over the file bytes; every failure names the field.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Cursor<'a> {
    fn err(&self, msg: String) -> Error {
        Error::ModelFile {
            path: self.path.to_path_buf(),
            msg,
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                self.err(format!(
                    "{what} at byte {} needs {n} bytes, only {} left",
                    self.pos,
                    self.bytes.len() - self.pos
                ))
            })?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// A length field, refused when larger than the bytes that remain.
    fn len(&mut self, raw: u64, what: &str) -> Result<usize> {
        let left = self.bytes.len() - self.pos;
        usize::try_from(raw)
            .ok()
            .filter(|&n| n <= left)
            .ok_or_else(|| self.err(format!("{what} {raw} exceeds the {left} bytes left")))
    }

    /// Skips the padding to the next multiple of 8; padding is reserved and must be zero.
    fn align8(&mut self, what: &str) -> Result<()> {
        let pad = (8 - self.pos % 8) % 8;
        let start = self.pos;
        let bytes = self.take(pad, what)?;
        match bytes.iter().position(|&b| b != 0) {
            Some(i) => Err(self.err(format!(
                "{what} at byte {} is {:#04x}, reserved bytes must be zero",
                start + i,
                bytes[i]
            ))),
            None => Ok(()),
        }
    }
}

impl ModelFile {
    /// Read and validate a model file.
    pub fn read(path: &Path) -> Result<ModelFile> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(bytes, path)
    }

    /// Validate in-memory file contents; `path` only names the source in errors.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<ModelFile> {
        let err = |msg: String| Error::ModelFile {
            path: path.to_path_buf(),
            msg,
        };
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(err(
                "not a facecap model file (the first 8 bytes are not \"FCAPMDL\\0\")".into(),
            ));
        }
        if bytes.len() < MIN_FILE_LEN {
            return Err(err(format!(
                "truncated: {} bytes, a model file has at least {MIN_FILE_LEN}",
                bytes.len()
            )));
        }
        let body = bytes.len() - 4;
        let stored = u32::from_le_bytes([bytes[body], bytes[body + 1], bytes[body + 2], bytes[body + 3]]);
        let actual = crc32fast::hash(&bytes[..body]);
        if stored != actual {
            return Err(err(format!(
                "checksum mismatch (stored CRC32 {stored:08x}, computed {actual:08x}): the file is \
                 truncated or corrupted"
            )));
        }
        let mut c = Cursor {
            bytes: &bytes[..body],
            pos: MAGIC.len(),
            path,
        };
        let version = c.u32("format version")?;
        if !SUPPORTED_VERSIONS.contains(&version) {
            return Err(err(format!(
                "format version {version} is not supported (this build reads version{} {})",
                if SUPPORTED_VERSIONS.len() > 1 { "s" } else { "" },
                SUPPORTED_VERSIONS
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let kind_len = c.u32("kind length")? as usize;
        if kind_len == 0 || kind_len > MAX_KIND_LEN {
            return Err(err(format!(
                "kind length {kind_len} is not in 1..={MAX_KIND_LEN}"
            )));
        }
        let kind = std::str::from_utf8(c.take(kind_len, "kind")?)
            .map_err(|e| err(format!("kind is not UTF-8: {e}")))?
            .to_string();
        c.align8("kind padding")?;
        let raw = c.u64("metadata length")?;
        let meta_len = c.len(raw, "metadata length")?;
        let metadata: serde_json::Value = serde_json::from_slice(c.take(meta_len, "metadata")?)
            .map_err(|e| err(format!("metadata is not valid JSON: {e}")))?;
        c.align8("metadata padding")?;
        let n_arrays = c.u64("array count")?;
        // Each array record needs at least 24 bytes, so the count is bounded by the file.
        let n_arrays = c.len(n_arrays.saturating_mul(24), "array count x 24")? / 24;
        let mut arrays: Vec<ArrayEntry> = Vec::with_capacity(n_arrays);
        for i in 0..n_arrays {
            let name_len = c.u32("array name length")? as usize;
            let at = c.pos;
            let head = c.take(4, "array dtype")?;
            let (code, ndim) = (head[0], head[1] as usize);
            if head[2] != 0 || head[3] != 0 {
                return Err(err(format!(
                    "array {i}: reserved bytes {} and {} are {:#04x} {:#04x}, must be zero",
                    at + 2,
                    at + 3,
                    head[2],
                    head[3]
                )));
            }
            if name_len == 0 || name_len > MAX_NAME_LEN {
                return Err(err(format!(
                    "array {i}: name length {name_len} is not in 1..={MAX_NAME_LEN}"
                )));
            }
            let name = std::str::from_utf8(c.take(name_len, "array name")?)
                .map_err(|e| err(format!("array {i}: name is not UTF-8: {e}")))?
                .to_string();
            let dtype = DType::from_code(code)
                .ok_or_else(|| err(format!("array `{name}`: unknown dtype code {code}")))?;
            if ndim > MAX_NDIM {
                return Err(err(format!(
                    "array `{name}`: {ndim} dimensions, at most {MAX_NDIM} allowed"
                )));
            }
            if arrays.iter().any(|a| a.name == name) {
                return Err(err(format!("array `{name}` appears twice")));
            }
            c.align8("array name padding")?;
            let mut dims = Vec::with_capacity(ndim);
            let mut count = 1usize;
            for _ in 0..ndim {
                let d = c.u64("array dimension")?;
                let d = usize::try_from(d)
                    .map_err(|_| err(format!("array `{name}`: dimension {d} too large")))?;
                count = count
                    .checked_mul(d)
                    .ok_or_else(|| err(format!("array `{name}`: element count overflows")))?;
                dims.push(d);
            }
            let raw = c.u64("array byte length")?;
            let len = c.len(raw, &format!("array `{name}` byte length"))?;
            if count.checked_mul(dtype.size()) != Some(len) {
                return Err(err(format!(
                    "array `{name}`: {len} data bytes do not match shape {dims:?} of {}",
                    dtype.name()
                )));
            }
            let start = c.pos;
            c.take(len, "array data")?;
            c.align8("array data padding")?;
            arrays.push(ArrayEntry {
                name,
                dtype,
                dims,
                start,
                len,
            });
        }
        if c.pos != body {
            return Err(err(format!(
                "{} unexpected bytes after the last array",
                body - c.pos
            )));
        }
        Ok(ModelFile {
            path: path.to_path_buf(),
            version,
            kind,
            metadata,
            bytes,
            arrays,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn version(&self) -> u32 {
        self.version
    }

    pub fn kind(&self) -> &str {
        &self.kind
    }

    pub fn metadata(&self) -> &serde_json::Value {
        &self.metadata
    }

    /// Array names in file order.
    pub fn names(&self) -> Vec<&str> {
        self.arrays.iter().map(|a| a.name.as_str()).collect()
    }

    /// Dtype and shape of an array, if present.
    pub fn info(&self, name: &str) -> Option<(DType, &[usize])> {
        self.arrays
            .iter()
            .find(|a| a.name == name)
            .map(|a| (a.dtype, a.dims.as_slice()))
    }

    fn err(&self, msg: String) -> Error {
        Error::ModelFile {
            path: self.path.clone(),
            msg,
        }
    }

    /// Refuse a file of another kind (a face model handed to a detector, say).
    pub fn expect_kind(&self, kind: &str) -> Result<()> {
        if self.kind == kind {
            Ok(())
        } else {
            Err(self.err(format!("holds a `{}` model, expected `{kind}`", self.kind)))
        }
    }

    fn entry(&self, name: &str) -> Result<&ArrayEntry> {
        self.arrays.iter().find(|a| a.name == name).ok_or_else(|| {
            self.err(format!(
                "no array named `{name}` (the file has: {})",
                self.names().join(", ")
            ))
        })
    }

    fn data(&self, a: &ArrayEntry) -> &[u8] {
        &self.bytes[a.start..a.start + a.len]
    }

    fn wrong_dtype(&self, a: &ArrayEntry, want: &str) -> Error {
        self.err(format!(
            "array `{}` is {}, expected {want}",
            a.name,
            a.dtype.name()
        ))
    }

    /// The index of the first NaN or infinite element of a floating-point array (`None` for a
    /// finite one, an integer array, or no such array); scans the stored bytes in place.
    pub fn first_non_finite(&self, name: &str) -> Option<usize> {
        let a = self.arrays.iter().find(|a| a.name == name)?;
        let d = self.data(a);
        match a.dtype {
            DType::F32 => d
                .chunks_exact(4)
                .position(|b| !f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite()),
            // An f16 is NaN or infinite exactly when its five exponent bits are all set.
            DType::F16 => d
                .chunks_exact(2)
                .position(|b| u16::from_le_bytes([b[0], b[1]]) & 0x7C00 == 0x7C00),
            DType::U32 | DType::U8 => None,
        }
    }

    /// A floating-point array (stored as f32 or f16) as f32, with its shape.
    pub fn array_f32(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let a = self.entry(name)?;
        let d = self.data(a);
        let values = match a.dtype {
            DType::F32 => d
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            DType::F16 => {
                use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};
                let bits: Vec<u16> = d
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect();
                // The slice conversion uses the CPU's F16C instructions where present.
                let mut values = vec![0.0f32; bits.len()];
                bits.reinterpret_cast::<half::f16>()
                    .convert_to_f32_slice(&mut values);
                values
            }
            _ => return Err(self.wrong_dtype(a, "f32 or f16")),
        };
        Ok((a.dims.clone(), values))
    }

    pub fn array_u32(&self, name: &str) -> Result<(Vec<usize>, Vec<u32>)> {
        let a = self.entry(name)?;
        if a.dtype != DType::U32 {
            return Err(self.wrong_dtype(a, "u32"));
        }
        let values = self
            .data(a)
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Ok((a.dims.clone(), values))
    }

    pub fn array_u8(&self, name: &str) -> Result<(Vec<usize>, Vec<u8>)> {
        let a = self.entry(name)?;
        if a.dtype != DType::U8 {
            return Err(self.wrong_dtype(a, "u8"));
        }
        Ok((a.dims.clone(), self.data(a).to_vec()))
    }
}
