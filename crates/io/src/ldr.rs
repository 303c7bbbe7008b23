//! PNG (streaming, 8/16-bit) and JPEG writers of sRGB-encoded rows.

use crate::atomic::{AtomicFile, Sink};
use crate::{Error, OutputOptions, PngCompression, Result, Row, RowWriter, SampleKind};
use std::path::{Path, PathBuf};

fn png_err(path: &Path, e: png::EncodingError) -> Error {
    match e {
        png::EncodingError::IoError(io) => Error::io(path, io),
        other => Error::format(path, format!("PNG encoder: {other}"), None),
    }
}

fn check_row_len(path: &Path, got: usize, want: usize) -> Result<()> {
    if got == want {
        Ok(())
    } else {
        Err(Error::usage(
            path,
            format!("row of {got} samples, expected {want}"),
        ))
    }
}

/// zlib-compressed `data` (iCCP's payload).
fn zlib(path: &Path, data: &[u8]) -> Result<Vec<u8>> {
    let mut c = libdeflater::Compressor::new(libdeflater::CompressionLvl::default());
    let mut out = vec![0; c.zlib_compress_bound(data.len())];
    let n = c
        .zlib_compress(data, &mut out)
        .map_err(|e| Error::format(path, format!("compressing the ICC profile: {e}"), None))?;
    out.truncate(n);
    Ok(out)
}

/// The payload of a PNG `iCCP` chunk holding `space`'s ICC profile (name, compression
/// method 0, the zlib stream). `path` names the output in errors.
pub fn iccp_payload(path: &Path, space: crate::OutputSpace) -> Result<Vec<u8>> {
    let mut iccp = b"hdrtm\0\0".to_vec();
    iccp.extend(zlib(path, space.icc_profile())?);
    Ok(iccp)
}

/// Encodes 8-bit RGB (or grey, `grey`) `pixels` as a baseline JPEG in memory at `quality`
/// (4:4:4 at 90 and above), with the APP segments `segments` (number, payload) after JFIF's
/// APP0, in order. `path` names the output in errors.
pub fn encode_jpeg(
    path: &Path,
    pixels: &[u8],
    (width, height): (u16, u16),
    grey: bool,
    quality: u8,
    segments: &[(u8, &[u8])],
) -> Result<Vec<u8>> {
    let err = |e: jpeg_encoder::EncodingError| match e {
        jpeg_encoder::EncodingError::IoError(io) => Error::io(path, io),
        other => Error::format(path, format!("JPEG encoder: {other}"), None),
    };
    let mut out = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100));
    if quality >= 90 {
        enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
    }
    for &(nr, data) in segments {
        enc.add_app_segment(nr, data.to_vec()).map_err(err)?;
    }
    let color = if grey {
        jpeg_encoder::ColorType::Luma
    } else {
        jpeg_encoder::ColorType::Rgb
    };
    enc.encode(pixels, width, height, color).map_err(err)?;
    Ok(out)
}

/// An ICC profile as JPEG APP2 payloads (`ICC_PROFILE\0`, sequence number,
/// count, data; ICC.1 annex B.4), in one or more segments.
pub fn icc_app2(icc: &[u8]) -> Vec<Vec<u8>> {
    const MAX: usize = 65535 - 2 - 14;
    let n = icc.len().div_ceil(MAX).max(1);
    icc.chunks(MAX)
        .enumerate()
        .map(|(i, c)| {
            let mut seg = b"ICC_PROFILE\0".to_vec();
            seg.extend([i as u8 + 1, n as u8]);
            seg.extend_from_slice(c);
            seg
        })
        .collect()
}

/// Streaming PNG writer: rows are filtered and deflated as they arrive, so memory does not
/// depend on the height. 8-bit or 16-bit RGB(A), tagged with its colour space. At
/// [`PngCompression::Fast`] (fdeflate), strips of rows are filtered and deflated on the
/// writer's own threads and joined into one stream (module `png_strips`); the other levels go
/// through the `png` crate's single stream.
pub struct PngWriter {
    path: PathBuf,
    file: Option<AtomicFile>,
    out: Option<PngOut>,
    row_samples: usize,
    height: usize,
    rows: usize,
    depth: u8,
    bytes: Vec<u8>,
}

impl PngWriter {
    /// Starts `path` (written to a temporary file until [`RowWriter::finish`]).
    pub fn create(
        path: &Path,
        width: usize,
        height: usize,
        channels: usize,
        options: &OutputOptions,
    ) -> Result<Self> {
        let (w, h) = (u32::try_from(width), u32::try_from(height));
        let (Ok(w), Ok(h)) = (w, h) else {
            return Err(Error::unsupported(
                path,
                format!("{width}×{height} is larger than PNG allows (2³¹ − 1)"),
            ));
        };
        if options.bit_depth != 8 && options.bit_depth != 16 {
            return Err(Error::usage(
                path,
                format!("PNG bit depth {} (use 8 or 16)", options.bit_depth),
            ));
        }
        let file = AtomicFile::create(path)?;
        let handle = file.sink()?;
        let mut enc = png::Encoder::new(handle, w, h);
        let space = options.space;
        enc.set_color(if channels == 4 {
            png::ColorType::Rgba
        } else {
            png::ColorType::Rgb
        });
        enc.set_depth(if options.bit_depth == 16 {
            png::BitDepth::Sixteen
        } else {
            png::BitDepth::Eight
        });
        if space == crate::OutputSpace::Srgb {
            // The sRGB chunk, and the gAMA/cHRM fallbacks the PNG specification gives for
            // it (11.3.2.5), which the encoder writes only when they are exactly those.
            enc.set_source_gamma(png::ScaledFloat::from_scaled(45455));
            enc.set_source_chromaticities(png::SourceChromaticities::new(
                (0.3127, 0.3290),
                (0.64, 0.33),
                (0.30, 0.60),
                (0.15, 0.06),
            ));
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        }
        enc.set_compression(match options.png_compression {
            PngCompression::None => png::Compression::NoCompression,
            PngCompression::Fast => png::Compression::Fast,
            PngCompression::Balanced => png::Compression::Balanced,
            PngCompression::High => png::Compression::High,
        });
        let mut writer = enc.write_header().map_err(|e| png_err(path, e))?;
        if space != crate::OutputSpace::Srgb {
            // iCCP and cICP both precede the image data; readers that know cICP prefer it.
            let iccp = iccp_payload(path, space)?;
            writer
                .write_chunk(png::chunk::ChunkType(*b"iCCP"), &iccp)
                .map_err(|e| png_err(path, e))?;
            writer
                .write_chunk(png::chunk::ChunkType(*b"cICP"), &space.cicp())
                .map_err(|e| png_err(path, e))?;
        }
        let bpp = channels * usize::from(options.bit_depth / 8);
        let out = if options.png_compression == PngCompression::Fast && crate::png_strips::usable()
        {
            PngOut::Strips(
                writer,
                crate::png_strips::Strips::new(width * bpp, bpp, height),
            )
        } else {
            PngOut::Stream(
                writer
                    .into_stream_writer_with_size(1 << 20)
                    .map_err(|e| png_err(path, e))?,
            )
        };
        Ok(PngWriter {
            path: path.to_path_buf(),
            file: Some(file),
            out: Some(out),
            row_samples: width * channels,
            height,
            rows: 0,
            depth: options.bit_depth,
            bytes: Vec::new(),
        })
    }
}

impl RowWriter for PngWriter {
    fn sample_kind(&self) -> SampleKind {
        if self.depth == 16 {
            SampleKind::U16
        } else {
            SampleKind::U8
        }
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        use std::io::Write;
        if self.rows >= self.height {
            return Err(Error::usage(&self.path, "more rows than the image height"));
        }
        let bytes: &[u8] = match (row, self.depth) {
            (Row::U8(r), 8) => {
                check_row_len(&self.path, r.len(), self.row_samples)?;
                r
            }
            (Row::U16(r), 16) => {
                check_row_len(&self.path, r.len(), self.row_samples)?;
                self.bytes.clear();
                self.bytes.extend(r.iter().flat_map(|v| v.to_be_bytes()));
                &self.bytes
            }
            _ => {
                return Err(Error::usage(
                    &self.path,
                    "row sample type does not match the PNG bit depth",
                ))
            }
        };
        let path = &self.path;
        match self.out.as_mut() {
            Some(PngOut::Stream(stream)) => {
                stream.write_all(bytes).map_err(|e| Error::io(path, e))?;
            }
            Some(PngOut::Strips(writer, strips)) => {
                strips
                    .push_row(bytes, &mut |b| write_idat(path, writer, b))
                    .map_err(|e| strip_err(path, e))?;
            }
            None => return Err(Error::usage(path, "writer already failed")),
        }
        self.rows += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if self.rows != self.height {
            return Err(Error::usage(
                &self.path,
                format!("{} of {} rows written", self.rows, self.height),
            ));
        }
        let path = &self.path;
        // The sink's last flush happens as `finish` drops it; `commit` reports its errors.
        match self.out.take() {
            Some(PngOut::Stream(stream)) => stream.finish().map_err(|e| png_err(path, e))?,
            Some(PngOut::Strips(mut writer, strips)) => {
                strips
                    .finish(&mut |b| write_idat(path, &mut writer, b))
                    .map_err(|e| strip_err(path, e))?;
                writer.finish().map_err(|e| png_err(path, e))?;
            }
            None => return Err(Error::usage(path, "writer already failed")),
        }
        let file = self
            .file
            .take()
            .ok_or_else(|| Error::usage(&self.path, "writer already finished"))?;
        file.commit()
    }
}

/// Where a [`PngWriter`]'s image data goes.
enum PngOut {
    /// The `png` crate's filter and deflate, one stream on the writer's thread.
    Stream(png::StreamWriter<'static, Sink>),
    /// Strips deflated on the writer's own threads, written as IDAT chunks by the `png`
    /// crate's writer.
    Strips(png::Writer<Sink>, crate::png_strips::Strips),
}

/// Writes a piece of the zlib stream as IDAT chunks (at most 1 GiB each: PNG's limit is
/// 2³¹ − 1 bytes).
fn write_idat(path: &Path, writer: &mut png::Writer<Sink>, bytes: &[u8]) -> Result<()> {
    for part in bytes.chunks(1 << 30) {
        writer
            .write_chunk(png::chunk::IDAT, part)
            .map_err(|e| png_err(path, e))?;
    }
    Ok(())
}

fn strip_err(path: &Path, e: crate::png_strips::StripError) -> Error {
    match e {
        crate::png_strips::StripError::Write(e) => e,
        crate::png_strips::StripError::Encoder(m) => {
            Error::format(path, format!("PNG encoder: {m}"), None)
        }
    }
}

/// JPEG writer (baseline, 4:2:0 at quality < 90, else 4:4:4). JPEG cannot be written row by
/// row with `jpeg-encoder`, so the 8-bit image (3 bytes a pixel) is buffered until
/// [`RowWriter::finish`]. Alpha is dropped.
pub struct JpegWriter {
    path: PathBuf,
    width: u16,
    height: u16,
    channels: usize,
    quality: u8,
    space: crate::OutputSpace,
    data: Vec<u8>,
}

impl JpegWriter {
    /// Starts `path`.
    pub fn create(
        path: &Path,
        width: usize,
        height: usize,
        channels: usize,
        options: &OutputOptions,
    ) -> Result<Self> {
        let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
            return Err(Error::unsupported(
                path,
                format!("{width}×{height} is larger than JPEG allows (65535 × 65535)"),
            ));
        };
        // Fail on an unwritable directory now, not after mapping the whole image.
        drop(AtomicFile::create(path)?);
        Ok(JpegWriter {
            path: path.to_path_buf(),
            width: w,
            height: h,
            channels,
            quality: options.jpeg_quality.clamp(1, 100),
            space: options.space,
            data: Vec::with_capacity(width * height * 3),
        })
    }
}

impl RowWriter for JpegWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::U8
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let Row::U8(r) = row else {
            return Err(Error::usage(&self.path, "JPEG takes 8-bit rows"));
        };
        check_row_len(&self.path, r.len(), self.width as usize * self.channels)?;
        if self.data.len() >= self.width as usize * self.height as usize * 3 {
            return Err(Error::usage(&self.path, "more rows than the image height"));
        }
        if self.channels == 3 {
            self.data.extend_from_slice(r);
        } else {
            self.data.extend(
                r.chunks_exact(self.channels)
                    .flat_map(|p| [p[0], p[1], p[2]]),
            );
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let want = self.width as usize * self.height as usize * 3;
        if self.data.len() != want {
            return Err(Error::usage(
                &self.path,
                format!(
                    "{} of {} rows written",
                    self.data.len() / (self.width as usize * 3),
                    self.height
                ),
            ));
        }
        let icc = icc_app2(self.space.icc_profile());
        let segments: Vec<(u8, &[u8])> = icc.iter().map(|s| (2, s.as_slice())).collect();
        let bytes = encode_jpeg(
            &self.path,
            &self.data,
            (self.width, self.height),
            false,
            self.quality,
            &segments,
        )?;
        let mut file = AtomicFile::create(&self.path)?;
        std::io::Write::write_all(&mut file, &bytes).map_err(|e| Error::io(&self.path, e))?;
        file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;

    fn opts(depth: u8) -> OutputOptions {
        OutputOptions {
            bit_depth: depth,
            ..OutputOptions::default()
        }
    }

    #[test]
    fn png_round_trip_8_and_16_bit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let mut w: Box<dyn RowWriter> = Box::new(PngWriter::create(&p, 3, 2, 3, &opts(8)).unwrap());
        w.write_row(Row::U8(&[1, 2, 3, 4, 5, 6, 7, 8, 9])).unwrap();
        w.write_row(Row::U8(&[10, 11, 12, 13, 14, 15, 16, 17, 18]))
            .unwrap();
        w.finish().unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(File::open(&p).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(&buf[..18], &(1..=18).collect::<Vec<u8>>()[..]);

        let p = dir.path().join("b.png");
        let mut w: Box<dyn RowWriter> =
            Box::new(PngWriter::create(&p, 1, 1, 4, &opts(16)).unwrap());
        assert_eq!(w.sample_kind(), SampleKind::U16);
        w.write_row(Row::U16(&[0x0102, 0xfffe, 7, 65535])).unwrap();
        w.finish().unwrap();
        let mut r = png::Decoder::new(std::io::BufReader::new(File::open(&p).unwrap()))
            .read_info()
            .unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        assert_eq!(&buf[..8], &[1, 2, 0xff, 0xfe, 0, 7, 0xff, 0xff]);
    }

    #[test]
    fn unfinished_or_short_writes_leave_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let mut w: Box<dyn RowWriter> = Box::new(PngWriter::create(&p, 2, 2, 3, &opts(8)).unwrap());
        w.write_row(Row::U8(&[0; 6])).unwrap();
        assert!(w.write_row(Row::U8(&[0; 5])).is_err());
        assert!(w.finish().is_err());
        let q = dir.path().join("b.jpg");
        let mut w: Box<dyn RowWriter> =
            Box::new(JpegWriter::create(&q, 2, 2, 3, &opts(8)).unwrap());
        w.write_row(Row::U8(&[0; 6])).unwrap();
        drop(w);
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no output and no temporary file"
        );
    }

    #[test]
    fn jpeg_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.jpg");
        let mut w: Box<dyn RowWriter> =
            Box::new(JpegWriter::create(&p, 16, 8, 4, &opts(8)).unwrap());
        for _ in 0..8 {
            w.write_row(Row::U8(&[200; 64])).unwrap();
        }
        w.finish().unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[..2], &[0xff, 0xd8]);
    }

    #[test]
    fn unwritable_directory_is_reported_with_the_path() {
        let p = Path::new("/nonexistent-dir-hdrtm/x.png");
        let err = PngWriter::create(p, 1, 1, 3, &opts(8)).err().unwrap();
        assert!(
            err.to_string().contains("nonexistent-dir-hdrtm/x.png"),
            "{err}"
        );
    }
}
