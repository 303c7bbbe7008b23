//! Whole images held in memory written to files (`hdrtm.write`).

use crate::errors::Failure;
use hdrtm_io::{OutputOptions, Row, SampleKind};
use std::path::Path;

/// Writes a whole image held in memory (rows of the writer's own sample type).
pub fn write_image(
    path: &Path,
    data: ImageData<'_>,
    width: usize,
    height: usize,
    channels: usize,
    options: &OutputOptions,
) -> Result<(), Failure> {
    let mut writer = hdrtm_io::create_writer(path, width, height, channels, options)?;
    let wanted = writer.sample_kind();
    let have = data.kind();
    if wanted != have {
        let name = |k| match k {
            SampleKind::U8 => "uint8",
            SampleKind::U16 => "uint16",
            SampleKind::F32 => "floating-point (linear display values)",
        };
        return Err(Failure::Value(format!(
            "{}: this format takes {} arrays, got {} (float arrays go to .exr/.pfm/.hdr, \
             uint8 to .png/.jpg, uint16 to .png)",
            path.display(),
            name(wanted),
            name(have)
        )));
    }
    let row = width * channels;
    for y in 0..height {
        let r = y * row..(y + 1) * row;
        match &data {
            ImageData::U8(d) => writer.write_row(Row::U8(&d[r]))?,
            ImageData::U16(d) => writer.write_row(Row::U16(&d[r]))?,
            ImageData::F32(d) => writer.write_row(Row::F32(&d[r]))?,
        }
    }
    writer.finish()?;
    Ok(())
}

/// Packed samples of an image to write.
pub enum ImageData<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
    F32(&'a [f32]),
}

impl ImageData<'_> {
    fn kind(&self) -> SampleKind {
        match self {
            ImageData::U8(_) => SampleKind::U8,
            ImageData::U16(_) => SampleKind::U16,
            ImageData::F32(_) => SampleKind::F32,
        }
    }
}
