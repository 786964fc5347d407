//! Writing `[T, H, W]` .npy files one frame at a time, for caches longer than memory.
//!
//! The NPY header holds the shape, and T is known only at the end, so the header is written with
//! a fixed length and padded with spaces (the format allows it), then rewritten in place once the
//! last frame is in. Reading uses ndarray-npy.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::CacheError;

/// Header length including magic and version: a multiple of 64 as the format asks, and enough
/// for any three 20-digit dimensions.
const HEADER_LEN: usize = 192;

/// An element type of a cache array.
pub(super) trait NpyElement: Copy {
    const DESCR: &'static str;
    fn append_le(self, out: &mut Vec<u8>);
}

impl NpyElement for f32 {
    const DESCR: &'static str = "<f4";
    fn append_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl NpyElement for u16 {
    const DESCR: &'static str = "<u2";
    fn append_le(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl NpyElement for u8 {
    const DESCR: &'static str = "|u1";
    fn append_le(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

pub(super) struct NpyFrameWriter {
    path: PathBuf,
    file: BufWriter<File>,
    descr: &'static str,
    rows: usize,
    cols: usize,
    frames: usize,
    buffer: Vec<u8>,
}

impl NpyFrameWriter {
    pub fn create<T: NpyElement>(path: &Path, rows: usize, cols: usize) -> Result<Self, CacheError> {
        let write_error = |source| CacheError::Write { path: path.to_owned(), source };
        let file = File::create(path).map_err(write_error)?;
        let mut file = BufWriter::new(file);
        file.write_all(&header(T::DESCR, [0, rows, cols])).map_err(write_error)?;
        Ok(Self { path: path.to_owned(), file, descr: T::DESCR, rows, cols, frames: 0, buffer: Vec::new() })
    }

    /// The frame's shape, (rows, cols).
    pub fn frame_shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Appends one frame of `rows × cols` values in row-major order.
    pub fn append<T: NpyElement>(&mut self, values: impl Iterator<Item = T>) -> Result<(), CacheError> {
        debug_assert_eq!(T::DESCR, self.descr);
        self.buffer.clear();
        for v in values {
            v.append_le(&mut self.buffer);
        }
        self.file
            .write_all(&self.buffer)
            .map_err(|source| CacheError::Write { path: self.path.clone(), source })?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the final shape into the header and flushes the file to disk.
    pub fn finish(mut self) -> Result<(), CacheError> {
        let write_error = |source| CacheError::Write { path: self.path.clone(), source };
        self.file.flush().map_err(write_error)?;
        let mut file = self.file.into_inner().map_err(|e| write_error(e.into_error()))?;
        file.seek(SeekFrom::Start(0)).map_err(write_error)?;
        file.write_all(&header(self.descr, [self.frames, self.rows, self.cols])).map_err(write_error)?;
        file.sync_all().map_err(write_error)
    }
}

fn header(descr: &str, shape: [usize; 3]) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        shape[0], shape[1], shape[2]
    );
    let mut out = Vec::with_capacity(HEADER_LEN);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&((HEADER_LEN - 10) as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(HEADER_LEN - 1, b' ');
    out.push(b'\n');
    out
}

/// How many bytes of data the .npy header at the start of `bytes` promises after itself (shape
/// times element size), or why the header cannot be read. Reading a file checks this against the
/// file's real length before allocating: a 1 KB file whose header claims (20, 10⁶, 10⁶) is refused,
/// not an 80 TB allocation.
pub(super) fn promised_bytes(bytes: &[u8]) -> Result<(usize, u128), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file (no \\x93NUMPY magic)".into());
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => {
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(format!("unknown .npy version {v}")),
    };
    let dict = bytes.get(start..start + header_len).ok_or("the header is cut short")?;
    let dict = std::str::from_utf8(dict).map_err(|_| "the header is not text")?;
    let field = |name: &str| dict.find(&format!("'{name}'")).map(|at| &dict[at + name.len() + 2..]);
    let shape = field("shape").ok_or("the header has no shape")?;
    let shape =
        shape.split_once('(').and_then(|(_, rest)| rest.split_once(')')).ok_or("the shape is not a tuple")?.0;
    let mut count: u128 = 1;
    for side in shape.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let side: u64 = side.parse().map_err(|_| format!("the shape ({shape}) is not a tuple of sizes"))?;
        count = count.saturating_mul(side as u128);
    }
    let descr = field("descr").ok_or("the header has no descr")?;
    let descr = descr.split('\'').nth(1).ok_or("the descr is not a string")?;
    let item: u128 = descr
        .trim_start_matches(['<', '>', '|', '='])
        .get(1..)
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| format!("unknown element type {descr:?}"))?;
    Ok((start + header_len, count.saturating_mul(item)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array3;
    use ndarray_npy::ReadNpyExt;

    #[test]
    fn the_promised_size_comes_from_the_header_without_reading_the_data() {
        let h = header("<f4", [20, 1_000_000, 1_000_000]);
        assert_eq!(promised_bytes(&h), Ok((HEADER_LEN, 20 * 1_000_000 * 1_000_000 * 4)));
        assert_eq!(promised_bytes(&header("|u1", [2, 3, 4])), Ok((HEADER_LEN, 24)));
        assert!(promised_bytes(b"not numpy at all").unwrap_err().contains("magic"));
        let mut cut = header("<u2", [1, 2, 3]);
        cut.truncate(40);
        assert!(promised_bytes(&cut).unwrap_err().contains("cut short"));
    }

    #[test]
    fn streamed_file_reads_back_with_ndarray_npy() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let mut writer = NpyFrameWriter::create::<f32>(&path, 2, 3).unwrap();
        for t in 0..4 {
            writer.append((0..6).map(|i| (t * 10 + i) as f32)).unwrap();
        }
        writer.finish().unwrap();
        let array = Array3::<f32>::read_npy(File::open(&path).unwrap()).unwrap();
        assert_eq!(array.shape(), &[4, 2, 3]);
        assert_eq!(array[[3, 1, 2]], 35.0);
        assert_eq!(header("<f4", [usize::MAX; 3]).len(), HEADER_LEN);
    }
}
