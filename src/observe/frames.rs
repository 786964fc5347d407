//! The cache's per-frame arrays (depth, masks), in memory or memory-mapped from their .npy files.
//!
//! A fit reads every frame's depth and masks in every iteration, but only a person's frames at a
//! time. Read into memory, an hour of 160 × 90 depth (float32) and labels would take 7 GB; mapped,
//! the pages are read from disk as the fit touches them and the OS may drop them again, so what
//! the process holds does not grow with the video. [`read_cache`](super::read_cache) maps the
//! files when it can (native byte order, aligned data: any file numpy or this crate writes) and
//! reads them into memory otherwise; tests and generators build arrays in memory.

use std::fmt;
use std::fs::File;
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

use memmap2::Mmap;
use ndarray::{Array3, ArrayView2, ArrayView3, Axis, CowArray, Ix2};
use ndarray_npy::{ViewElement, ViewNpyExt};

/// A `[frames, rows, cols]` array.
pub struct Frames<T> {
    storage: Storage<T>,
}

enum Storage<T> {
    Owned(Array3<T>),
    /// The whole .npy file, and where in it the data lie (row-major): checked when it was mapped.
    Mapped {
        map: Arc<Mmap>,
        offset: usize,
        dim: (usize, usize, usize),
        element: PhantomData<T>,
    },
}

impl<T: ViewElement + Clone> Frames<T> {
    /// Maps the .npy file at `path`; `None` when it cannot be viewed in place (another byte
    /// order, misaligned data, another element type or rank, a damaged file, or mapping failed):
    /// the caller reads it the ordinary way, which also names what is wrong with it.
    pub(super) fn map(path: &Path) -> Option<Self> {
        let file = File::open(path).ok()?;
        // SAFETY: the map is read-only, and a cache's files are written once into a staging
        // directory and published by renaming it; nothing writes to them in place while they
        // are read. (A file truncated underneath by another program would fault, as it would
        // for any mapped file.)
        let map = unsafe { Mmap::map(&file) }.ok()?;
        // Parsing the header is slow next to reading a few pixels, so it is parsed once, here.
        let view = ArrayView3::<T>::view_npy(&map).ok()?;
        if !view.is_standard_layout() {
            return None;
        }
        let (offset, dim) = (view.as_ptr() as usize - map.as_ptr() as usize, view.dim());
        Some(Self { storage: Storage::Mapped { map: Arc::new(map), offset, dim, element: PhantomData } })
    }

    /// The whole array (no copy).
    pub fn view(&self) -> ArrayView3<'_, T> {
        match &self.storage {
            Storage::Owned(array) => array.view(),
            Storage::Mapped { map, offset, dim, .. } => {
                // SAFETY: `view_npy` made this very view when the file was mapped: the data at
                // `offset` are aligned for T, in row-major order and `dim` long, and every bit
                // pattern is a valid T (the element types of a cache are plain numbers). The map
                // lives as long as `self`, and it is read-only.
                unsafe { ArrayView3::from_shape_ptr(*dim, map.as_ptr().add(*offset).cast::<T>()) }
            }
        }
    }

    /// (frames, rows, cols).
    pub fn dim(&self) -> (usize, usize, usize) {
        self.view().dim()
    }

    /// Frame `t`.
    ///
    /// # Panics
    /// If `t` is not a frame of the array.
    pub fn frame(&self, t: usize) -> ArrayView2<'_, T> {
        self.view().index_axis_move(Axis(0), t)
    }

    /// Whether the array is read from a memory-mapped file.
    pub fn is_mapped(&self) -> bool {
        matches!(self.storage, Storage::Mapped { .. })
    }

    /// The array in memory (a copy when mapped).
    pub fn into_owned(self) -> Array3<T> {
        match self.storage {
            Storage::Owned(array) => array,
            Storage::Mapped { .. } => self.view().to_owned(),
        }
    }
}

impl<T> From<Array3<T>> for Frames<T> {
    fn from(array: Array3<T>) -> Self {
        Self { storage: Storage::Owned(array) }
    }
}

impl<T: Clone> Clone for Frames<T> {
    fn clone(&self) -> Self {
        let storage = match &self.storage {
            Storage::Owned(array) => Storage::Owned(array.clone()),
            Storage::Mapped { map, offset, dim, .. } => {
                Storage::Mapped { map: Arc::clone(map), offset: *offset, dim: *dim, element: PhantomData }
            }
        };
        Self { storage }
    }
}

impl<T: ViewElement + Clone + PartialEq> PartialEq for Frames<T> {
    fn eq(&self, other: &Self) -> bool {
        self.view() == other.view()
    }
}

impl<T: ViewElement + Clone> fmt::Debug for Frames<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = if self.is_mapped() { "mapped" } else { "in memory" };
        write!(f, "Frames({:?}, {kind})", self.dim())
    }
}

/// The cache's depth: `[frames, rows, cols]` normalised disparity in [0, 1] (1 = nearest),
/// stored as float32 or as uint16 (value · 65535), read as f32 either way.
#[derive(Clone)]
pub struct Disparity(DisparityStorage);

#[derive(Clone)]
enum DisparityStorage {
    F32(Frames<f32>),
    U16(Frames<u16>),
}

impl Disparity {
    /// Maps a float32 or uint16 .npy file; `None` as [`Frames::map`].
    pub(super) fn map(path: &Path) -> Option<Self> {
        Frames::map(path)
            .map(DisparityStorage::F32)
            .or_else(|| Frames::map(path).map(DisparityStorage::U16))
            .map(Self)
    }

    /// Kept as uint16 (as the file stores it), converted frame by frame when read.
    pub(super) fn from_u16(frames: Frames<u16>) -> Self {
        Self(DisparityStorage::U16(frames))
    }

    /// (frames, rows, cols).
    pub fn dim(&self) -> (usize, usize, usize) {
        match &self.0 {
            DisparityStorage::F32(f) => f.dim(),
            DisparityStorage::U16(f) => f.dim(),
        }
    }

    /// Frame `t` as f32 (borrowed when stored as f32, converted from uint16 otherwise).
    ///
    /// # Panics
    /// If `t` is not a frame of the array.
    pub fn frame(&self, t: usize) -> CowArray<'_, f32, Ix2> {
        match &self.0 {
            DisparityStorage::F32(f) => f.frame(t).into(),
            DisparityStorage::U16(f) => f.frame(t).mapv(|v| f32::from(v) / 65535.0).into(),
        }
    }

    /// Frame `t`'s values at row-major `pixels` (without converting the rest of the frame).
    ///
    /// # Panics
    /// If `t` is not a frame or a pixel is outside the grid.
    pub fn sample(&self, t: usize, pixels: impl IntoIterator<Item = usize>) -> Vec<f32> {
        fn gather<T: ViewElement + Clone>(
            frames: &Frames<T>,
            t: usize,
            pixels: impl IntoIterator<Item = usize>,
            convert: impl Fn(&T) -> f32,
        ) -> Vec<f32> {
            let frame = frames.frame(t);
            let cols = frame.ncols();
            pixels.into_iter().map(|p| convert(&frame[[p / cols, p % cols]])).collect()
        }
        match &self.0 {
            DisparityStorage::F32(f) => gather(f, t, pixels, |v| *v),
            DisparityStorage::U16(f) => gather(f, t, pixels, |v| f32::from(*v) / 65535.0),
        }
    }

    /// Whether the array is read from a memory-mapped file.
    pub fn is_mapped(&self) -> bool {
        match &self.0 {
            DisparityStorage::F32(f) => f.is_mapped(),
            DisparityStorage::U16(f) => f.is_mapped(),
        }
    }

    /// The whole array as f32 in memory.
    pub fn to_owned(&self) -> Array3<f32> {
        match &self.0 {
            DisparityStorage::F32(f) => f.view().to_owned(),
            DisparityStorage::U16(f) => f.view().mapv(|v| f32::from(v) / 65535.0),
        }
    }
}

impl From<Array3<f32>> for Disparity {
    fn from(array: Array3<f32>) -> Self {
        Self(DisparityStorage::F32(array.into()))
    }
}

/// Equal values, however stored (uint16 compares as the f32 it reads as).
impl PartialEq for Disparity {
    fn eq(&self, other: &Self) -> bool {
        self.dim() == other.dim() && (0..self.dim().0).all(|t| self.frame(t) == other.frame(t))
    }
}

impl fmt::Debug for Disparity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            DisparityStorage::F32(frames) => write!(f, "Disparity(f32 {frames:?})"),
            DisparityStorage::U16(frames) => write!(f, "Disparity(u16 {frames:?})"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::ShapeBuilder;
    use ndarray_npy::WriteNpyExt;

    fn write<T: ndarray_npy::WritableElement>(path: &Path, array: &Array3<T>) {
        array.write_npy(File::create(path).unwrap()).unwrap();
    }

    #[test]
    fn a_mapped_file_reads_as_the_array_written() {
        let dir = tempfile::tempdir().unwrap();
        let array = Array3::from_shape_fn((4, 3, 5), |(t, y, x)| (t * 100 + y * 10 + x) as f32);
        write(&dir.path().join("a.npy"), &array);
        let frames = Frames::<f32>::map(&dir.path().join("a.npy")).unwrap();
        assert!(frames.is_mapped());
        assert_eq!(frames.dim(), (4, 3, 5));
        assert_eq!(frames.frame(2), array.index_axis(Axis(0), 2));
        assert_eq!(frames, Frames::from(array.clone()));
        assert_eq!(frames.clone().into_owned(), array);
    }

    #[test]
    fn uint16_disparity_is_mapped_and_scaled_frame_by_frame() {
        let dir = tempfile::tempdir().unwrap();
        let raw = Array3::from_shape_fn((2, 2, 3), |(t, y, x)| (t * 30000 + y * 1000 + x) as u16);
        write(&dir.path().join("d.npy"), &raw);
        let depth = Disparity::map(&dir.path().join("d.npy")).unwrap();
        assert!(depth.is_mapped());
        assert_eq!(depth.dim(), (2, 2, 3));
        assert_eq!(depth.frame(1)[[1, 2]], 31002.0 / 65535.0);
        assert_eq!(depth.sample(1, [5, 0]), vec![31002.0 / 65535.0, 30000.0 / 65535.0]);
        assert_eq!(depth.to_owned(), raw.mapv(|v| f32::from(v) / 65535.0));
    }

    #[test]
    fn what_cannot_be_viewed_in_place_is_not_mapped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f64.npy");
        write(&path, &Array3::<f64>::zeros((1, 2, 2)));
        assert!(Frames::<f32>::map(&path).is_none() && Disparity::map(&path).is_none());
        // Column-major data would need other strides: read into memory instead.
        let fortran = Array3::from_shape_fn((2, 3, 4).f(), |(t, y, x)| (t * 12 + y * 4 + x) as u8);
        write(&path, &fortran);
        assert!(Frames::<u8>::map(&path).is_none());
        std::fs::write(&path, b"not an npy file").unwrap();
        assert!(Frames::<u8>::map(&path).is_none());
        assert!(Frames::<u8>::map(&dir.path().join("missing.npy")).is_none());
    }
}
