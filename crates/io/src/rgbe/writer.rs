//! [`RgbeWriter`].

use super::color::rgb_to_rgbe;
use super::scanline::encode_scanline;
use crate::atomic::AtomicFile;
use crate::{Result, Row, RowWriter, SampleKind};
use std::path::Path;

/// Writer of linear float rows as a Radiance picture (`FORMAT=32-bit_rle_rgbe`, standard
/// orientation, new-style RLE). Alpha, when given, is dropped.
pub struct RgbeWriter {
    out: AtomicFile,
    width: usize,
    height: usize,
    channels: usize,
    rows: usize,
    pixels: Vec<[u8; 4]>,
    planes: Vec<u8>,
    encoded: Vec<u8>,
}

impl RgbeWriter {
    /// Creates the writer for `width × height` pixels of `channels` (3 or 4) values.
    pub fn create(path: &Path, width: usize, height: usize, channels: usize) -> Result<Self> {
        crate::check_output_shape(path, width, height, channels)?;
        let mut out = AtomicFile::create(path)?;
        let header = format!(
            "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nSOFTWARE=hdrtm {}\n\n-Y {height} +X {width}\n",
            env!("CARGO_PKG_VERSION")
        );
        out.write_all_named(header.as_bytes())?;
        Ok(RgbeWriter {
            out,
            width,
            height,
            channels,
            rows: 0,
            pixels: Vec::with_capacity(width),
            planes: Vec::with_capacity(width * 4),
            encoded: Vec::with_capacity(width * 5 + 4),
        })
    }
}

impl RowWriter for RgbeWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::F32
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let path = self.out.target();
        let data = crate::float_row(
            path,
            "RGBE",
            row,
            (self.width, self.channels),
            (self.rows, self.height),
        )?;
        self.pixels.clear();
        self.pixels.extend(
            data.chunks_exact(self.channels)
                .map(|p| rgb_to_rgbe([p[0], p[1], p[2]])),
        );
        self.encoded.clear();
        encode_scanline(&self.pixels, &mut self.planes, &mut self.encoded);
        self.out.write_all_named(&self.encoded)?;
        self.rows += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.out.commit_rows(self.rows, self.height)
    }
}
