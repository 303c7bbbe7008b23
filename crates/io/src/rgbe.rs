//! Radiance RGBE (`.hdr`, `.pic`): a streaming reader and a writer.
//!
//! A Radiance picture is a text header ending with an empty line, a resolution string
//! (`-Y 768 +X 512`) and one scanline after another, each flat (4 bytes a pixel), old-style
//! run-length encoded (a pixel `1,1,1,n` repeats the previous one) or new-style RLE (`2,2,hi,lo`
//! then four channel planes of runs and literals). The reader follows Radiance's
//! `getheader`, `str2resolu`, `freadcolrs` and `colr_color` (`src/common/header.c`,
//! `resolu.c`, `color.c`); the writer follows `setcolr` and `fwritecolrs`.

mod color;
mod header;
mod reader;
mod scanline;
mod writer;

pub use color::{rgb_to_rgbe, rgb_to_xyz_matrix, rgbe_to_rgb, RADIANCE_PRIMARIES};
pub use reader::{decode_bytes, RgbeReader};
pub use scanline::encode_scanline;
pub use writer::RgbeWriter;

use std::io::{self, Read};

/// Read buffer size.
const BUF_SIZE: usize = 1 << 18;

/// A minimal buffered byte source that knows its offset, so that the per-byte path of the
/// RLE decoder is an inlined index rather than a `Read` call.
struct Src<R> {
    inner: R,
    buf: Box<[u8]>,
    pos: usize,
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
}

impl<R: Read> Src<R> {
    fn new(inner: R) -> Self {
        Src {
            inner,
            buf: vec![0; BUF_SIZE].into_boxed_slice(),
            pos: 0,
            end: 0,
            base: 0,
        }
    }

    fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Refills an exhausted buffer; `false` at end of file.
    #[cold]
    fn refill(&mut self) -> io::Result<bool> {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        loop {
            match self.inner.read(&mut self.buf) {
                Ok(n) => {
                    self.end = n;
                    return Ok(n > 0);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }

    #[inline]
    fn byte(&mut self) -> io::Result<Option<u8>> {
        if self.pos == self.end && !self.refill()? {
            return Ok(None);
        }
        let b = self.buf[self.pos];
        self.pos += 1;
        Ok(Some(b))
    }

    /// The bytes read from the file but not consumed yet (perhaps none).
    #[inline]
    fn buffered(&self) -> &[u8] {
        &self.buf[self.pos..self.end]
    }

    /// Consumes `n` of the [`Src::buffered`] bytes.
    #[inline]
    fn consume(&mut self, n: usize) {
        debug_assert!(n <= self.end - self.pos);
        self.pos += n;
    }

    /// Fills `dst`; `false` if the file ends first.
    #[inline]
    fn read_exact(&mut self, dst: &mut [u8]) -> io::Result<bool> {
        if self.end - self.pos >= dst.len() {
            dst.copy_from_slice(&self.buf[self.pos..self.pos + dst.len()]);
            self.pos += dst.len();
            return Ok(true);
        }
        let mut done = 0;
        while done < dst.len() {
            if self.pos == self.end && !self.refill()? {
                return Ok(false);
            }
            let n = (self.end - self.pos).min(dst.len() - done);
            dst[done..done + n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
            self.pos += n;
            done += n;
        }
        Ok(true)
    }

    /// Passes over `n` bytes; `false` if the file ends first.
    #[inline]
    fn skip(&mut self, mut n: usize) -> io::Result<bool> {
        loop {
            let here = n.min(self.end - self.pos);
            self.pos += here;
            n -= here;
            if n == 0 {
                return Ok(true);
            }
            if !self.refill()? {
                return Ok(false);
            }
        }
    }
}

/// Test inputs shared by the modules' tests.
#[cfg(test)]
mod test_files {
    use crate::{Error, ImageInfo, Limits, Result};

    pub(super) fn decode(bytes: &[u8]) -> Result<(ImageInfo, Vec<f32>)> {
        super::decode_bytes(bytes, &Limits::default())
    }

    pub(super) fn file(res: &str, data: &[u8]) -> Vec<u8> {
        let mut v = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n{res}\n").into_bytes();
        v.extend_from_slice(data);
        v
    }

    pub(super) fn expect_format_error(bytes: &[u8], needle: &str) {
        match decode(bytes) {
            Err(Error::Format { message, .. }) => {
                assert!(message.contains(needle), "{message:?} lacks {needle:?}")
            }
            other => panic!("expected a format error with {needle:?}, got {other:?}"),
        }
    }
}
