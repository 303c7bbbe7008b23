//! Where the chunks are (the offset tables after the headers) and reading one chunk.

use super::map_exr_error;
use crate::{Error, Limits, Result};
use exr::block::chunk::{
    CompressedBlock, CompressedScanLineBlock, CompressedTileBlock, TileCoordinates,
};
use exr::math::Vec2;
use exr::meta::attribute::IntegerBounds;
use exr::meta::{BlockDescription, MetaData};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Counts the bytes the header parser consumes, to find the offset tables after it.
pub(super) struct Counting<'a, R> {
    pub(super) inner: &'a mut R,
    pub(super) pos: u64,
}

impl<R: Read> Read for Counting<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos += n as u64;
        Ok(n)
    }
}

/// Reads part `part`'s chunk offset table: the tables follow the headers (ending at
/// `headers_end`), one per part, in part order.
pub(super) fn read_offsets<R: Read + Seek>(
    path: &Path,
    src: &mut R,
    meta: &MetaData,
    part: usize,
    headers_end: u64,
    limits: &Limits,
) -> Result<Vec<u64>> {
    let table_bytes = (meta.headers[part].chunk_count as u64).saturating_mul(8);
    limits.check_alloc(path, table_bytes)?;
    let before: u64 = meta.headers[..part]
        .iter()
        .map(|h| h.chunk_count as u64 * 8)
        .sum();
    let table_at = headers_end + before;
    src.seek(SeekFrom::Start(table_at))
        .map_err(|e| Error::io(path, e))?;
    let mut raw = vec![0u8; table_bytes as usize];
    src.read_exact(&mut raw).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            Error::truncated(path, "the chunk offset table", Some(table_at))
        } else {
            Error::io(path, e)
        }
    })?;
    Ok(raw
        .chunks_exact(8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8-byte chunk")))
        .collect())
}

/// What reading a chunk needs of the reader, borrowed apart from its source.
pub(super) struct Part<'a> {
    pub(super) path: &'a Path,
    pub(super) meta: &'a MetaData,
    pub(super) part: usize,
    pub(super) offsets: &'a [u64],
    /// Lines in a row of chunks.
    pub(super) block_height: usize,
}

impl Part<'_> {
    /// Reads chunk `index` of the part into `buf` (recycled: fresh buffers for every chunk
    /// cost page faults) and checks that it is the block expected there.
    pub(super) fn read_chunk<R: Read + Seek>(
        &self,
        src: &mut R,
        index: usize,
        expect: (usize, usize),
        mut buf: Vec<u8>,
    ) -> Result<(Vec<u8>, IntegerBounds, u64)> {
        let at = *self.offsets.get(index).ok_or_else(|| {
            Error::format(
                self.path,
                format!("chunk {index} is missing from the offset table"),
                None,
            )
        })?;
        let failed = |e| map_exr_error(self.path, e, Some(at));
        src.seek(SeekFrom::Start(at))
            .map_err(|e| Error::io(self.path, e))?;
        let header = &self.meta.headers[self.part];
        let wrong = || {
            Error::format(
                self.path,
                format!("chunk {index} is not the block its offset table entry names"),
                Some(at),
            )
        };
        // The chunk's leading integers as the crate's `Chunk::read` reads them, the pixels
        // into `buf`.
        let mut int = || -> Result<i32> {
            let mut b = [0u8; 4];
            src.read_exact(&mut b).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    Error::truncated(self.path, "OpenEXR data", Some(at))
                } else {
                    Error::io(self.path, e)
                }
            })?;
            Ok(i32::from_le_bytes(b))
        };
        if self.meta.requirements.is_multilayer() && int()? != self.part as i32 {
            return Err(wrong());
        }
        let block = match header.blocks {
            BlockDescription::ScanLines => CompressedBlock::ScanLine(CompressedScanLineBlock {
                y_coordinate: int()?,
                compressed_pixels_le: Vec::new(),
            }),
            BlockDescription::Tiles(_) => {
                let [x, y, lx, ly] = [int()?, int()?, int()?, int()?];
                if x < 0 || y < 0 || lx < 0 || ly < 0 {
                    return Err(wrong());
                }
                CompressedBlock::Tile(CompressedTileBlock {
                    coordinates: TileCoordinates {
                        tile_index: Vec2(x as usize, y as usize),
                        level_index: Vec2(lx as usize, ly as usize),
                    },
                    compressed_pixels_le: Vec::new(),
                })
            }
        };
        let size = int()?;
        let size = usize::try_from(size)
            .ok()
            .filter(|&n| n <= header.max_block_byte_size())
            .ok_or_else(|| {
                Error::format(
                    self.path,
                    format!("chunk {index} claims {size} bytes"),
                    Some(at),
                )
            })?;
        buf.clear();
        let got = (&mut *src)
            .take(size as u64)
            .read_to_end(&mut buf)
            .map_err(|e| Error::io(self.path, e))?;
        if got != size {
            return Err(Error::truncated(self.path, "OpenEXR data", Some(at)));
        }
        let coordinates = header.get_block_data_indices(&block).map_err(failed)?;
        let (tx, ty) = expect;
        if coordinates.tile_index != Vec2(tx, ty) || coordinates.level_index != Vec2(0, 0) {
            return Err(wrong());
        }
        let bounds = header
            .get_absolute_block_pixel_coordinates(coordinates)
            .map_err(failed)?;
        bounds.validate(Some(header.layer_size)).map_err(failed)?;
        // Whole rows of chunks, inside the part: what both decoding paths index by.
        let (x, y) = (bounds.position.x() as usize, bounds.position.y() as usize);
        let y0 = ty * self.block_height;
        let in_place = y == y0
            && y + bounds.size.y() == header.layer_size.y().min(y0 + self.block_height)
            && x + bounds.size.x() <= header.layer_size.x();
        if !in_place {
            return Err(Error::format(
                self.path,
                format!("chunk {index} has the wrong size"),
                Some(at),
            ));
        }
        Ok((buf, bounds, at))
    }
}
