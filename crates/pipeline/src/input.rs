//! Inputs by path, with `-` as standard input. A two-pass run reads its input twice, and a
//! pipe can be read once: standard input, and any input that is not a regular file (a FIFO,
//! `/dev/stdin` on a pipe, a process substitution), is read whole into memory once (under
//! the decode limits' allocation bound) and both passes decode that copy.

use hdrtm_io::{ImageInfo, OpenOptions, RowReader};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

/// What errors and reports call standard input.
pub const STDIN_NAME: &str = "<standard input>";

/// The inputs read into memory, by path as given.
static HELD: Mutex<Vec<(PathBuf, Arc<[u8]>)>> = Mutex::new(Vec::new());

/// Whether `path` means standard input.
pub fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Whether `path` is read once into memory: standard input, or anything that exists but is
/// not a regular file or a directory (FIFOs, character devices).
fn read_once(path: &Path) -> bool {
    is_stdin(path) || std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// The bytes of `path`, read on the first call.
fn held_bytes(path: &Path, options: &OpenOptions) -> hdrtm_io::Result<Arc<[u8]>> {
    let mut held = HELD.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((_, b)) = held.iter().find(|(p, _)| p == path) {
        return Ok(Arc::clone(b));
    }
    let bytes = if is_stdin(path) {
        let name = Path::new(STDIN_NAME);
        hdrtm_io::read_all_bounded(std::io::stdin().lock(), name, &options.limits)?
    } else {
        let file = std::fs::File::open(path).map_err(|e| hdrtm_io::Error::io(path, e))?;
        hdrtm_io::read_all_bounded(file, path, &options.limits)?
    };
    held.push((path.to_path_buf(), Arc::clone(&bytes)));
    Ok(bytes)
}

/// Opens `path` (`-`: standard input) for reading rows.
pub fn open(path: &Path, options: &OpenOptions) -> hdrtm_io::Result<Box<dyn RowReader>> {
    if !read_once(path) {
        return hdrtm_io::open(path, options);
    }
    let bytes = held_bytes(path, options)?;
    let len = bytes.len();
    let name = if is_stdin(path) {
        Path::new(STDIN_NAME)
    } else {
        path
    };
    let mut reader = HeldReader {
        inner: hdrtm_io::open_bytes(bytes, name, options)?,
        info: None,
    };
    let mut info = reader.inner.info().clone();
    let what = if is_stdin(path) {
        "standard input"
    } else {
        "not a regular file"
    };
    info.notes.push((
        "input".into(),
        format!("{what}, read once into memory ({len} bytes)"),
    ));
    reader.info = Some(info);
    Ok(Box::new(reader))
}

/// Decodes all of `path` (`-`: standard input) into one buffer.
pub fn read_image(path: &Path, options: &OpenOptions) -> hdrtm_io::Result<(ImageInfo, Vec<f32>)> {
    if !read_once(path) {
        return hdrtm_io::read_image(path, options);
    }
    let mut reader = open(path, options)?;
    let info = reader.info().clone();
    let len = info.row_len() * info.height;
    options
        .limits
        .check_alloc(&info.path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    hdrtm_core::memory::advise_huge_pages(&mut data);
    if info.row_len() > 0 {
        for row in data.chunks_exact_mut(info.row_len()) {
            reader.read_row(row)?;
        }
    }
    Ok((info, data))
}

/// A reader of the in-memory copy, whose `info` says where the bytes came from.
struct HeldReader {
    inner: Box<dyn RowReader>,
    info: Option<ImageInfo>,
}

impl RowReader for HeldReader {
    fn info(&self) -> &ImageInfo {
        self.info.as_ref().unwrap_or_else(|| self.inner.info())
    }
    fn read_row(&mut self, dst: &mut [f32]) -> hdrtm_io::Result<()> {
        self.inner.read_row(dst)
    }
    fn announce_rows(&mut self, wanted: hdrtm_io::RowFilter) {
        self.inner.announce_rows(wanted);
    }
    fn skip_row(&mut self) -> hdrtm_io::Result<()> {
        self.inner.skip_row()
    }
    fn read_rest_half(
        &mut self,
        dst: &mut [half::f16],
        progress: &mut dyn FnMut(usize),
    ) -> hdrtm_io::Result<()> {
        self.inner.read_rest_half(dst, progress)
    }
}
