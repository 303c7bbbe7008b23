use crate::{atomic, Error, ImageInfo, Limits, Result, RowReader, RowWriter};
use std::io::Read;
use std::path::Path;

/// HDR input container formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFormat {
    /// Radiance RGBE (`.hdr`, `.pic`, `.rgbe`).
    Rgbe,
    /// OpenEXR (`.exr`).
    Exr,
    /// Portable float map (`.pfm`).
    Pfm,
}

impl InputFormat {
    /// Short name for messages and tables.
    pub fn name(self) -> &'static str {
        match self {
            InputFormat::Rgbe => "Radiance RGBE",
            InputFormat::Exr => "OpenEXR",
            InputFormat::Pfm => "PFM",
        }
    }
}

/// How to open an input.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OpenOptions {
    /// Decode limits.
    pub limits: Limits,
    /// OpenEXR only: which part, view or layer to read, by name or by part index. `None`
    /// reads the first part that carries RGB (or Y) channels, and its default view/layer.
    pub exr_part: Option<String>,
    /// How a file's white (OpenEXR `chromaticities`) is brought onto D65.
    pub adaptation: crate::color::Adaptation,
    /// Bring a file whose primaries reach outside Rec. 709 (OpenEXR `chromaticities`, RGBE
    /// `PRIMARIES=` or XYZE) into linear Rec. 2020 instead of Rec. 709, so that none of its
    /// colours is clipped ([`crate::color::WorkingSpace`]); [`crate::ImageInfo::working`]
    /// says which. Off by default: rows are Rec. 709.
    pub wide_working: bool,
}

/// Detects the format from the first bytes of `path`, falling back to the extension for
/// Radiance files that lack the `#?RADIANCE` signature (old files start with a command line).
pub fn detect_format(path: &Path) -> Result<InputFormat> {
    let mut file = atomic::open_file(path)?;
    let mut magic = [0u8; 4];
    let mut got = 0;
    while got < magic.len() {
        match file.read(&mut magic[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(Error::io(path, e)),
        }
    }
    detect_magic(&magic[..got], path)
}

/// The format from a file's first bytes (`magic`, up to 4), else `path`'s extension.
fn detect_magic(magic: &[u8], path: &Path) -> Result<InputFormat> {
    let got = magic.len();
    if got == 0 {
        return Err(Error::format(path, "file is empty", Some(0)));
    }
    if magic.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        return Ok(InputFormat::Exr);
    }
    if (magic.starts_with(b"PF") || magic.starts_with(b"Pf"))
        && magic.get(2).is_some_and(|c| c.is_ascii_whitespace())
    {
        return Ok(InputFormat::Pfm);
    }
    if magic.starts_with(b"#?") {
        return Ok(InputFormat::Rgbe);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("hdr" | "pic" | "rgbe" | "rad") => Ok(InputFormat::Rgbe),
        Some("exr") => Err(Error::format(
            path,
            "not an OpenEXR file (bad magic number)",
            Some(0),
        )),
        Some("pfm") => Err(Error::format(
            path,
            "not a PFM file (expected 'PF' or 'Pf')",
            Some(0),
        )),
        _ => Err(Error::format(
            path,
            "unrecognised file: not OpenEXR, PFM or Radiance RGBE (by magic number or extension)",
            Some(0),
        )),
    }
}

/// Opens `path` for streaming, detecting its format.
pub fn open(path: &Path, options: &OpenOptions) -> Result<Box<dyn RowReader>> {
    match detect_format(path)? {
        InputFormat::Rgbe => {
            let mut r = crate::rgbe::RgbeReader::open(path, &options.limits)?;
            r.set_colour(options.adaptation, options.wide_working);
            Ok(Box::new(r))
        }
        InputFormat::Pfm => Ok(Box::new(crate::pfm::PfmReader::open(
            path,
            &options.limits,
        )?)),
        InputFormat::Exr => crate::exr::open(path, options),
    }
}

/// Opens a whole file held in memory (standard input, read once, for two passes); `name`
/// names it in `info` and in errors.
pub fn open_bytes(
    bytes: std::sync::Arc<[u8]>,
    name: &Path,
    options: &OpenOptions,
) -> Result<Box<dyn RowReader>> {
    let magic = &bytes[..bytes.len().min(4)];
    let format = detect_magic(magic, name)?;
    let src = std::io::Cursor::new(std::sync::Arc::clone(&bytes));
    Ok(match format {
        InputFormat::Rgbe => {
            let mut r =
                crate::rgbe::RgbeReader::from_reader(src, name.to_path_buf(), &options.limits)?;
            r.set_colour(options.adaptation, options.wide_working);
            Box::new(r)
        }
        InputFormat::Pfm => Box::new(crate::pfm::PfmReader::from_reader(
            src,
            name.to_path_buf(),
            &options.limits,
        )?),
        InputFormat::Exr => Box::new(crate::exr::ExrReader::new(name, src, options)?),
    })
}

/// Reads all of `src` (standard input) into memory for [`open_bytes`], refusing more than
/// the allocation limit before holding it; `name` names it in errors.
pub fn read_all_bounded(
    mut src: impl Read,
    name: &Path,
    limits: &crate::Limits,
) -> Result<std::sync::Arc<[u8]>> {
    let cap = limits.max_alloc;
    let mut bytes = Vec::new();
    // The format first: `/dev/zero` or text is refused at once, not after `cap` bytes.
    (&mut src)
        .take(4)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(name, e))?;
    detect_magic(&bytes, name)?;
    (&mut src)
        .take(cap.saturating_add(1).saturating_sub(bytes.len() as u64))
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(name, e))?;
    limits.check_alloc(name, bytes.len() as u64)?;
    Ok(bytes.into())
}

/// Decodes all of `path` into one buffer of `height × width × channels` values.
pub fn read_image(path: &Path, options: &OpenOptions) -> Result<(ImageInfo, Vec<f32>)> {
    let mut reader = open(path, options)?;
    let info = reader.info().clone();
    let len = info.row_len() * info.height;
    options
        .limits
        .check_alloc(path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    // Fresh zero pages, faulting in 2 MiB at a time where the system allows it.
    hdrtm_core::memory::advise_huge_pages(&mut data);
    if info.row_len() > 0 {
        for row in data.chunks_exact_mut(info.row_len()) {
            reader.read_row(row)?;
        }
    }
    Ok((info, data))
}

/// Output formats, chosen by the output file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFormat {
    /// PNG, 8- or 16-bit sRGB.
    Png,
    /// JPEG (baseline, 8-bit sRGB).
    Jpeg,
    /// OpenEXR, linear float display values.
    Exr,
    /// PFM, linear float display values.
    Pfm,
    /// Radiance RGBE, linear display values.
    Rgbe,
}

impl OutputFormat {
    /// The format named `name` (an extension: png, jpg, jpeg, exr, pfm, hdr, pic, rgbe).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::from_path(Path::new(&format!("x.{name}")))
    }

    /// The format for `path`'s extension, if it has a known one.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "png" => OutputFormat::Png,
            "jpg" | "jpeg" => OutputFormat::Jpeg,
            "exr" => OutputFormat::Exr,
            "pfm" => OutputFormat::Pfm,
            "hdr" | "pic" | "rgbe" => OutputFormat::Rgbe,
            _ => return None,
        })
    }
}

/// PNG deflate effort.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PngCompression {
    /// Stored blocks only: fastest, largest.
    None,
    /// The `png` crate's fastest real compression (fdeflate): the default.
    #[default]
    Fast,
    /// Balanced zlib compression.
    Balanced,
    /// Highest zlib compression: slowest, smallest.
    High,
}

/// Options for [`create_writer`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputOptions {
    /// PNG only: 8 or 16.
    pub bit_depth: u8,
    /// JPEG only: quality 1..=100.
    pub jpeg_quality: u8,
    /// PNG only: compression effort.
    pub png_compression: PngCompression,
    /// The format, whatever the output's extension (needed for `-`, standard output);
    /// `None`: by the extension.
    pub format: Option<OutputFormat>,
    /// PNG and JPEG: the colour space the pixels are converted to and tagged with.
    pub space: crate::OutputSpace,
    /// The primaries of the linear rows the writer is given: Rec. 709 (the default), or the
    /// wide working space a reader chose ([`crate::ImageInfo::working`]); PNG, JPEG and
    /// OpenEXR convert them to `space`, PFM and Radiance take Rec. 709 only.
    pub working: crate::color::WorkingSpace,
    /// How colours of the working space outside `space` are brought into it (PNG, JPEG and
    /// OpenEXR outputs of rows in the wide working space).
    pub gamut: crate::color::GamutMapping,
}

impl Default for OutputOptions {
    fn default() -> Self {
        OutputOptions {
            bit_depth: 8,
            jpeg_quality: 92,
            png_compression: PngCompression::Fast,
            format: None,
            space: crate::OutputSpace::Srgb,
            working: crate::color::WorkingSpace::Rec709,
            gamut: crate::color::GamutMapping::TowardGrey,
        }
    }
}

/// Creates a writer for `path` (format from `options.format`, else its extension; `-` is
/// standard output, see [`crate::atomic`]) of `width × height` pixels with
/// `channels` (3, or 4 to keep alpha where the format can). The file appears only when the
/// writer's `finish` succeeds.
pub fn create_writer(
    path: &Path,
    width: usize,
    height: usize,
    channels: usize,
    options: &OutputOptions,
) -> Result<Box<dyn RowWriter>> {
    let format = options.format.or_else(|| OutputFormat::from_path(path));
    let format = format.ok_or_else(|| {
        Error::usage(
            path,
            "unknown output extension (use .png, .jpg, .exr, .pfm or .hdr)",
        )
    })?;
    crate::check_output_shape(path, width, height, channels)?;
    // The HDR spaces need the bits: 16-bit PNG, whatever `bit_depth` says.
    let hdr_options;
    let options = if options.space.hdr_peak().is_some() {
        if format != OutputFormat::Png {
            return Err(Error::usage(
                path,
                format!(
                    "--output-space {} writes 16-bit PNG: name the output .png",
                    options.space.name()
                ),
            ));
        }
        hdr_options = OutputOptions {
            bit_depth: 16,
            ..*options
        };
        &hdr_options
    } else {
        options
    };
    // sRGB from Rec. 709 is encoded by the mapping itself (its fast table); other spaces, and
    // rows in the wide working space, take linear rows.
    let working = options.working;
    let wide = |w: Box<dyn RowWriter>| -> Box<dyn RowWriter> {
        match (options.space, working) {
            (crate::OutputSpace::Srgb, crate::color::WorkingSpace::Rec709) => w,
            (space, _) => Box::new(
                crate::space::SpaceWriter::new(path, w, space, channels, working)
                    .with_gamut(options.gamut),
            ),
        }
    };
    if working != crate::color::WorkingSpace::Rec709
        && matches!(format, OutputFormat::Pfm | OutputFormat::Rgbe)
    {
        return Err(Error::usage(
            path,
            "PFM and Radiance outputs hold linear Rec. 709: the rows must be too",
        ));
    }
    match format {
        OutputFormat::Png => Ok(wide(Box::new(crate::ldr::PngWriter::create(
            path, width, height, channels, options,
        )?))),
        OutputFormat::Jpeg => Ok(wide(Box::new(crate::ldr::JpegWriter::create(
            path, width, height, channels, options,
        )?))),
        OutputFormat::Exr => Ok(Box::new(crate::exr::ExrWriter::create_from(
            path,
            width,
            height,
            channels,
            options.space,
            working,
            options.gamut,
        )?)),
        // PFM and Radiance pictures written here hold linear Rec. 709 and nothing says so
        // (PFM has no header field for it), so they take no other space.
        OutputFormat::Pfm | OutputFormat::Rgbe if options.space != crate::OutputSpace::Srgb => {
            Err(Error::usage(
                path,
                format!(
                    "PFM and Radiance outputs hold linear Rec. 709 and cannot record another \
                     space: --output-space {} needs .png, .jpg or .exr",
                    options.space.name()
                ),
            ))
        }
        OutputFormat::Pfm => Ok(Box::new(crate::pfm::PfmWriter::create(
            path, width, height, channels,
        )?)),
        OutputFormat::Rgbe => Ok(Box::new(crate::rgbe::RgbeWriter::create(
            path, width, height, channels,
        )?)),
    }
}

/// One row of the support table: the single source of the README's format table
/// (`hdrtm --list-formats` prints it; a test checks the README holds it verbatim).
#[derive(Debug, Clone, Copy)]
pub struct FormatSupport {
    /// Format name.
    pub name: &'static str,
    /// File extensions.
    pub extensions: &'static str,
    /// What is read.
    pub reads: &'static str,
    /// What is written.
    pub writes: &'static str,
}

/// Every format hdrtm reads or writes.
pub const FORMATS: &[FormatSupport] = &[
    FormatSupport {
        name: "Radiance RGBE",
        extensions: "`.hdr` `.pic` `.rgbe`",
        reads: "new-style RLE, flat and old-style RLE scanlines; all 8 orientations; files without `#?RADIANCE`; `EXPOSURE=` (sets `k`); `PRIMARIES=` (converted to Rec. 709, or to the wide working space Rec. 2020 where they reach outside it, the white adapted by `--chromatic-adaptation`; Radiance's standard primaries read as Rec. 709, as before); `FORMAT=32-bit_rle_xyze` (converted likewise, its white adapted)",
        writes: "linear Rec. 709 display values, RLE (sRGB space only)",
    },
    FormatSupport {
        name: "OpenEXR",
        extensions: "`.exr`",
        reads: "scanline, tiled, mip/rip-mapped (level 0); half, float, uint; NONE, RLE, ZIPS, ZIP, PIZ, PXR24, B44, B44A, DWAA, DWAB; RGB(A), Y, Y/RY/BY (subsampled chroma); multi-part and multi-view (`--exr-part`); `chromaticities` (converted to Rec. 709, or to the wide working space Rec. 2020 where they reach outside it, the white adapted to D65 by `--chromatic-adaptation`, Bradford by default); `whiteLuminance` (sets `k`); data window ≠ display window",
        writes: "linear display values, 32-bit float, ZIP; `chromaticities` of `--output-space` (srgb: Rec. 709; display-p3, rec2020: converted to those primaries)",
    },
    FormatSupport {
        name: "PFM",
        extensions: "`.pfm`",
        reads: "`PF` (RGB) and `Pf` (grey), little- and big-endian",
        writes: "linear Rec. 709 display values, `PF` little-endian (PFM cannot record a space: sRGB only)",
    },
    FormatSupport {
        name: "PNG",
        extensions: "`.png`",
        reads: "—",
        writes: "8-bit (default) or 16-bit (`--bit-depth 16`), streamed row by row (at the default `--png-compression fast`, filtered and deflated in strips on every core); `--png-compression`; tagged: sRGB chunk with gAMA/cHRM, or ICC profile and cICP for `--output-space display-p3|rec2020`; HDR, 16-bit: `--output-space rec2100-pq|rec2100-hlg`",
    },
    FormatSupport {
        name: "JPEG",
        extensions: "`.jpg` `.jpeg`",
        reads: "—",
        writes: "8-bit baseline, `--quality` (4:4:4 at 90 and above); ICC profile of `--output-space` (sRGB by default); `--gain-map`: Ultra HDR / ISO 21496-1 gain-map JPEG",
    },
];

/// The support table as Markdown.
pub fn formats_markdown() -> String {
    let mut s = String::from("| format | extensions | reads | writes |\n|---|---|---|---|\n");
    for f in FORMATS {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            f.name, f.extensions, f.reads, f.writes
        ));
    }
    s
}
