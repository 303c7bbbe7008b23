//! [`ExrWriter`]: linear `f32` RGB(A), ZIP (16-line blocks), scanline, increasing line order.

use crate::atomic::AtomicFile;
use crate::{Error, Result, Row, RowWriter, SampleKind};
use exr::block::chunk::Chunk;
use exr::block::writer::ChunksWriter;
use exr::block::{BlockIndex, UncompressedBlock};
use exr::compression::Compression;
use exr::math::Vec2;
use exr::meta::attribute::{ChannelDescription, Chromaticities, LineOrder, SampleType, Text};
use exr::meta::header::Header;
use exr::meta::BlockDescription;
use exr::prelude::SmallVec;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Rows queued between [`RowWriter::write_row`] and the encoder thread.
const QUEUE_ROWS: usize = 64;

/// Writes linear `f32` RGB or RGBA rows as a 32-bit float, ZIP-compressed scanline
/// OpenEXR file.
///
/// Rows stream to an encoder thread that compresses each 16-line block as soon as it is
/// complete (the `exr` crate's writer is a closure over all chunks), so memory does not grow
/// with the height. The file appears only when [`RowWriter::finish`] succeeds.
pub struct ExrWriter {
    path: PathBuf,
    width: usize,
    height: usize,
    channels: usize,
    rows: usize,
    /// Linear Rec. 709 (or the wide working space) to the output space's primaries (`None`:
    /// the same primaries).
    matrix: Option<[[f32; 3]; 3]>,
    /// Rows in the wide working space: how what falls outside the output space is brought
    /// in (by default [`crate::color::into_gamut`]).
    gamut: Option<crate::color::GamutMapper>,
    sender: Option<SyncSender<Vec<f32>>>,
    worker: Option<JoinHandle<Result<AtomicFile>>>,
}

impl std::fmt::Debug for ExrWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExrWriter")
            .field("path", &self.path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("channels", &self.channels)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

/// `Write + Seek` over an [`AtomicFile`], as the `exr` writer needs to patch the offset table.
struct SeekWrite<'a>(&'a mut AtomicFile);

impl Write for SeekWrite<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

impl Seek for SeekWrite<'_> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos).map_err(|e| match e {
            Error::Io { error, .. } => error,
            other => std::io::Error::other(other.to_string()),
        })
    }
}

impl ExrWriter {
    /// Creates the writer; `channels` is 3 (RGB) or 4 (RGBA). The file's `chromaticities`
    /// are Rec. 709's (D65), the values as given.
    pub fn create(path: &Path, width: usize, height: usize, channels: usize) -> Result<Self> {
        Self::create_in(path, width, height, channels, crate::OutputSpace::Srgb)
    }

    /// [`ExrWriter::create`] for rows of linear Rec. 709 values that are converted to the
    /// primaries of `space` (a 3 × 3 matrix, both D65; alpha untouched) and tagged with its
    /// `chromaticities`. The values stay linear: only the primaries of `space` apply.
    pub fn create_in(
        path: &Path,
        width: usize,
        height: usize,
        channels: usize,
        space: crate::OutputSpace,
    ) -> Result<Self> {
        Self::create_from(
            path,
            width,
            height,
            channels,
            space,
            crate::color::WorkingSpace::Rec709,
            crate::color::GamutMapping::TowardGrey,
        )
    }

    /// [`ExrWriter::create_in`] for rows in the working space `from`: a wide one's display
    /// values (in [0, 1]) are converted and brought into `space`'s gamut by `gamut` as the
    /// 8- and 16-bit outputs are ([`crate::space::SpaceWriter`]).
    #[allow(clippy::too_many_arguments)]
    pub fn create_from(
        path: &Path,
        width: usize,
        height: usize,
        channels: usize,
        space: crate::OutputSpace,
        from: crate::color::WorkingSpace,
        gamut: crate::color::GamutMapping,
    ) -> Result<Self> {
        crate::check_output_shape(path, width, height, channels)?;
        if i32::try_from(width).is_err() || i32::try_from(height).is_err() {
            return Err(Error::usage(
                path,
                format!("{width}×{height} is too large for OpenEXR"),
            ));
        }
        let names: &[&str] = if channels == 4 {
            &["A", "B", "G", "R"]
        } else {
            &["B", "G", "R"]
        };
        let list: SmallVec<[ChannelDescription; 5]> = names
            .iter()
            .map(|n| ChannelDescription::new(Text::from(*n), SampleType::F32, true))
            .collect();
        let mut header = Header::new(Text::from("rgba"), Vec2(width, height), list).with_encoding(
            Compression::ZIP16,
            BlockDescription::ScanLines,
            LineOrder::Increasing,
        );
        header.own_attributes.layer_name = None;
        let p = space.primaries();
        let xy = |c: [f64; 2]| Vec2(c[0] as f32, c[1] as f32);
        header.shared_attributes.chromaticities = Some(Chromaticities {
            red: xy(p.red),
            green: xy(p.green),
            blue: xy(p.blue),
            white: xy(p.white),
        });
        let matrix =
            (p != from.primaries()).then(|| space.matrix_from(from).map(|r| r.map(|v| v as f32)));
        let gamut =
            (from != crate::color::WorkingSpace::Rec709 && p != from.primaries()).then(|| {
                let m = space.matrix_from(from);
                crate::color::GamutMapper::new(gamut, &m, space.luminance_weights())
            });
        // Channel order in each line of a block: the sorted names above, as interleaved indices.
        let order: Vec<usize> = if channels == 4 {
            vec![3, 2, 1, 0]
        } else {
            vec![2, 1, 0]
        };

        let mut file = AtomicFile::create(path)?;
        let (sender, receiver) = sync_channel::<Vec<f32>>(QUEUE_ROWS);
        let target = path.to_path_buf();
        let worker = std::thread::Builder::new()
            .name("hdrtm-exr-writer".into())
            .spawn(move || -> Result<AtomicFile> {
                let headers: SmallVec<[Header; 3]> = SmallVec::from_vec(vec![header]);
                let written =
                    exr::block::write(SeekWrite(&mut file), headers, true, |meta, chunks| {
                        let lines = Compression::ZIP16.scan_lines_per_block();
                        for (index, y0) in (0..height).step_by(lines).enumerate() {
                            let n = lines.min(height - y0);
                            let mut data = Vec::with_capacity(n * width * channels * 4);
                            for _ in 0..n {
                                // A closed channel means rows are missing: abort, leaving no file.
                                let row =
                                    receiver.recv().map_err(|_| exr::error::Error::Aborted)?;
                                for &c in &order {
                                    for x in 0..width {
                                        data.extend_from_slice(
                                            &row[x * channels + c].to_ne_bytes(),
                                        );
                                    }
                                }
                            }
                            let block = UncompressedBlock {
                                index: BlockIndex {
                                    layer: 0,
                                    pixel_position: Vec2(0, y0),
                                    pixel_size: Vec2(width, n),
                                    level: Vec2(0, 0),
                                },
                                data,
                            };
                            let chunk: Chunk = block.compress_to_chunk(&meta.headers)?;
                            chunks.write_chunk(index, chunk)?;
                        }
                        Ok(())
                    });
                match written {
                    Ok(()) => Ok(file),
                    Err(exr::error::Error::Aborted) => Err(Error::usage(
                        &target,
                        "the image was not complete: rows are missing",
                    )),
                    Err(exr::error::Error::Io(e)) => Err(Error::io(&target, e)),
                    Err(e) => Err(Error::format(
                        &target,
                        format!("cannot encode OpenEXR: {e}"),
                        None,
                    )),
                }
            })
            .map_err(|e| Error::io(path, e))?;
        Ok(ExrWriter {
            path: path.to_path_buf(),
            width,
            height,
            channels,
            rows: 0,
            matrix,
            gamut,
            sender: Some(sender),
            worker: Some(worker),
        })
    }

    /// Closes the queue and waits for the encoder thread's result.
    fn join(&mut self) -> Result<AtomicFile> {
        self.sender = None;
        match self.worker.take() {
            Some(worker) => worker.join().unwrap_or_else(|_| {
                Err(Error::format(
                    &self.path,
                    "the OpenEXR encoder panicked",
                    None,
                ))
            }),
            None => Err(Error::usage(&self.path, "the writer has already failed")),
        }
    }
}

impl RowWriter for ExrWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::F32
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let Row::F32(values) = row else {
            return Err(Error::usage(
                &self.path,
                "the OpenEXR writer takes f32 rows",
            ));
        };
        if values.len() != self.width * self.channels {
            return Err(Error::usage(
                &self.path,
                format!(
                    "row {} has {} values, expected {} ({}×{})",
                    self.rows,
                    values.len(),
                    self.width * self.channels,
                    self.width,
                    self.channels
                ),
            ));
        }
        if self.rows >= self.height {
            return Err(Error::usage(
                &self.path,
                format!("more than {} rows written", self.height),
            ));
        }
        let mut values = values.to_vec();
        if let Some(m) = &self.matrix {
            for px in values.chunks_exact_mut(self.channels) {
                let c = [px[0], px[1], px[2]];
                for (i, row) in m.iter().enumerate() {
                    px[i] = row[0] * c[0] + row[1] * c[1] + row[2] * c[2];
                }
                if let Some(g) = &self.gamut {
                    let c = g.apply([px[0], px[1], px[2]].map(|v| {
                        if v.is_finite() {
                            f64::from(v)
                        } else {
                            0.0
                        }
                    }));
                    for (d, v) in px.iter_mut().zip(c) {
                        *d = v as f32;
                    }
                }
            }
        }
        let sent = match &self.sender {
            Some(sender) => sender.send(values).is_ok(),
            None => false,
        };
        if !sent {
            // The encoder stopped early: report why.
            return Err(self.join().err().unwrap_or_else(|| {
                Error::format(&self.path, "the OpenEXR encoder stopped early", None)
            }));
        }
        self.rows += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let complete = self.rows == self.height;
        let file = self.join();
        if !complete {
            // Dropping the temporary file removes it.
            drop(file);
            return Err(Error::usage(
                &self.path,
                format!("only {} of {} rows were written", self.rows, self.height),
            ));
        }
        file?.commit()
    }
}

impl Drop for ExrWriter {
    fn drop(&mut self) {
        if self.worker.is_some() {
            let _ = self.join();
        }
    }
}
