//! OpenEXR chunks for the decompressor tests (`piz.rs`, `b44.rs`): the compressed chunks of a
//! file as the `exr` crate reads them, the corpus's OpenEXR files, and a small generator.

use exr::block::chunk::{Chunk, CompressedBlock};
use exr::block::UncompressedBlock;
use exr::meta::header::Header;
use exr::meta::MetaData;
use exr::prelude::*;
use std::io::Cursor;
use std::path::PathBuf;

/// A compressed chunk: its header's index, its bounds and its compressed bytes.
pub struct CodecChunk {
    pub layer: usize,
    pub bounds: IntegerBounds,
    pub compressed: Vec<u8>,
    pub chunk: Chunk,
}

/// Every chunk of `file` whose part is compressed with one of `codecs`, has no subsampled
/// channel and is not stored raw (as long as its uncompressed data).
pub fn codec_chunks(file: &[u8], codecs: &[Compression]) -> (MetaData, Vec<CodecChunk>) {
    let reader = exr::block::read(Cursor::new(file), false).expect("exr meta data");
    let meta = reader.meta_data().clone();
    let mut out = Vec::new();
    for chunk in reader.all_chunks(false).expect("exr chunks") {
        let chunk = chunk.expect("exr chunk");
        let header = &meta.headers[chunk.layer_index];
        // By kind: DWAA and DWAB carry a compression level.
        let kind = std::mem::discriminant(&header.compression);
        if !codecs.iter().any(|c| std::mem::discriminant(c) == kind)
            || header
                .channels
                .list
                .iter()
                .any(|c| c.sampling != Vec2(1, 1))
        {
            continue;
        }
        let compressed = match &chunk.compressed_block {
            CompressedBlock::ScanLine(b) => b.compressed_pixels_le.clone(),
            CompressedBlock::Tile(b) => b.compressed_pixels_le.clone(),
            _ => continue,
        };
        let bounds = header
            .get_absolute_block_pixel_coordinates(
                header
                    .get_block_data_indices(&chunk.compressed_block)
                    .unwrap(),
            )
            .unwrap();
        if compressed.len() == bounds.size.area() * header.channels.bytes_per_pixel {
            continue; // stored raw
        }
        out.push(CodecChunk {
            layer: chunk.layer_index,
            bounds,
            compressed,
            chunk,
        });
    }
    (meta, out)
}

/// Decodes every chunk of `file` compressed with `codecs` both by the crate and by `ours`
/// and asserts the same bytes (the crate's are native-endian, ours little-endian: callers
/// run on little-endian machines); returns how many chunks were compared.
pub fn assert_same_as_the_crate(
    file: &[u8],
    codecs: &[Compression],
    what: &str,
    ours: impl Fn(&Header, &[u8], IntegerBounds) -> exr::error::Result<Vec<u8>>,
) -> usize {
    let (meta, chunks) = codec_chunks(file, codecs);
    for c in &chunks {
        let header = &meta.headers[c.layer];
        let reference = UncompressedBlock::decompress_chunk(c.chunk.clone(), &meta, false)
            .unwrap_or_else(|e| panic!("{what}: the crate fails: {e}"))
            .data;
        let mine = ours(header, &c.compressed, c.bounds)
            .unwrap_or_else(|e| panic!("{what}: ours fails on {:?}: {e}", c.bounds));
        assert!(
            mine == reference,
            "{what}: block {:?} differs ({} bytes)",
            c.bounds,
            mine.len()
        );
    }
    chunks.len()
}

/// Decodes every chunk of `file` compressed with `codecs` with only some lines wanted (`ours`,
/// a codec's `decompress_lines`):
/// every 10th line from each start (the estimate's sampling grid), one line (the first, the
/// last, any) and random sets; each wanted line must be the crate's. Returns how many
/// chunks were compared.
pub fn assert_wanted_lines_as_the_crate(
    file: &[u8],
    codecs: &[Compression],
    what: &str,
    rng: &mut Rng,
    ours: DecompressLines,
) -> usize {
    let (meta, list) = codec_chunks(file, codecs);
    for c in &list {
        let header = &meta.headers[c.layer];
        let reference = UncompressedBlock::decompress_chunk(c.chunk.clone(), &meta, false)
            .unwrap_or_else(|e| panic!("{what}: the crate fails: {e}"))
            .data;
        let h = c.bounds.size.y();
        let line = reference.len() / h;
        let mut sets: Vec<Vec<bool>> = (0..10.min(h))
            .map(|start| (0..h).map(|j| j % 10 == start).collect())
            .collect();
        for one in [0, h - 1, rng.below(h as u32) as usize] {
            sets.push((0..h).map(|j| j == one).collect());
        }
        for _ in 0..4 {
            let odds = 1 + rng.below(4);
            sets.push((0..h).map(|_| rng.below(odds + 1) == 0).collect());
        }
        for set in sets {
            let mine = ours(header, &c.compressed, c.bounds, &|j| set[j])
                .unwrap_or_else(|e| panic!("{what}: ours fails on {:?}: {e}", c.bounds));
            assert_eq!(mine.len(), reference.len(), "{what}");
            for j in (0..h).filter(|&j| set[j]) {
                let range = j * line..(j + 1) * line;
                assert!(
                    mine[range.clone()] == reference[range],
                    "{what}: block {:?}, line {j} of the wanted {set:?} differs",
                    c.bounds
                );
            }
        }
    }
    list.len()
}

/// Decodes every chunk compressed with `codecs` of every corpus file both ways (see
/// [`assert_same_as_the_crate`]) and returns how many files had such chunks; `None` without
/// the corpus (a skip, or a panic under `CI`).
pub fn corpus_same_as_the_crate(
    codecs: &[Compression],
    ours: impl Fn(&Header, &[u8], IntegerBounds) -> exr::error::Result<Vec<u8>> + Copy,
) -> Option<usize> {
    let mut count = 0;
    for (name, bytes) in corpus_exr_files()? {
        let n = assert_same_as_the_crate(&bytes, codecs, &name, ours);
        if n > 0 {
            eprintln!("{name}: {n} {:?} chunks identical", codecs[0]);
            count += 1;
        }
    }
    Some(count)
}

/// The corpus's OpenEXR files that the crate parses, sorted, with their names relative to
/// the corpus; `None` without the corpus (a skip, or a panic under `CI`).
pub fn corpus_exr_files() -> Option<Vec<(String, Vec<u8>)>> {
    let dir = super::corpus()?;
    let mut stack = vec![dir.clone()];
    let mut names: Vec<PathBuf> = Vec::new();
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "exr") {
                names.push(path);
            }
        }
    }
    names.sort();
    let files = names
        .into_iter()
        .map(|path| {
            let name = path.strip_prefix(&dir).unwrap().display().to_string();
            (name, std::fs::read(&path).unwrap())
        })
        // Files the crate cannot parse are the reader tests' business.
        .filter(|(_, bytes)| exr::block::read(Cursor::new(&bytes[..]), false).is_ok())
        .collect();
    Some(files)
}

/// xorshift32.
pub struct Rng(pub u32);

impl Rng {
    pub fn next(&mut self) -> u32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        self.0
    }
    pub fn below(&mut self, n: u32) -> u32 {
        self.next() % n
    }
}

/// `channels` written by the crate as one part of `size` with `compression` and `blocks`.
pub fn write_exr(
    size: Vec2<usize>,
    compression: Compression,
    blocks: Blocks,
    channels: SmallVec<[AnyChannel<FlatSamples>; 4]>,
) -> Vec<u8> {
    let layer = Layer::new(
        size,
        LayerAttributes::named("codec"),
        Encoding {
            compression,
            blocks,
            line_order: LineOrder::Increasing,
        },
        AnyChannels::sort(channels),
    );
    let mut file = Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_buffered(&mut file)
        .unwrap();
    file.into_inner()
}

/// A decompressor under test: the uncompressed little-endian bytes of a chunk.
pub type Decompress = fn(&Header, &[u8], IntegerBounds) -> exr::error::Result<Vec<u8>>;

/// A codec's `decompress_lines`: [`Decompress`] with the lines wanted.
pub type DecompressLines = fn(
    &Header,
    &[u8],
    IntegerBounds,
    &(dyn Fn(usize) -> bool + Sync),
) -> exr::error::Result<Vec<u8>>;

/// Asserts that `c` decodes whole and that every shorter prefix of it is an error.
pub fn assert_every_truncation_is_an_error(header: &Header, c: &CodecChunk, ours: Decompress) {
    assert!(ours(header, &c.compressed, c.bounds).is_ok());
    for n in 0..c.compressed.len() {
        assert!(
            ours(header, &c.compressed[..n], c.bounds).is_err(),
            "truncated to {n} of {} bytes",
            c.compressed.len()
        );
    }
}

/// Flips one to three bits of `c` 3000 times (`seed` picks them): asserts no panic and that a
/// success has the block's size; returns how many flips gave an error and how many changed
/// the output (errors included).
pub fn flip_bits(header: &Header, c: &CodecChunk, ours: Decompress, seed: u32) -> (usize, usize) {
    let size = c.bounds.size.area() * header.channels.bytes_per_pixel;
    let good = ours(header, &c.compressed, c.bounds).unwrap();
    let mut rng = Rng(seed);
    let (mut errors, mut changed) = (0, 0);
    for _ in 0..3000 {
        let mut bytes = c.compressed.clone();
        for _ in 0..1 + rng.below(3) {
            let i = rng.below(bytes.len() as u32) as usize;
            bytes[i] ^= 1 << rng.below(8);
        }
        match ours(header, &bytes, c.bounds) {
            Ok(out) => {
                assert_eq!(out.len(), size);
                changed += usize::from(out != good);
            }
            Err(_) => {
                errors += 1;
                changed += 1;
            }
        }
    }
    (errors, changed)
}

/// Asserts a decompressor's edges on the chunk `c`: a block `wider` pixels wider than the
/// data is an error, and so is an empty chunk; a raw chunk (as long as its pixels: OpenEXR
/// stores one so when compressing does not pay) comes back as it is; `handles` refuses a
/// subsampled channel (left to the crate) and accepts `header`.
pub fn assert_edges(
    header: &Header,
    c: &CodecChunk,
    ours: Decompress,
    handles: fn(&Header) -> bool,
    wider: usize,
) {
    let mut bounds = c.bounds;
    bounds.size = Vec2(bounds.size.x() + wider, bounds.size.y());
    assert!(ours(header, &c.compressed, bounds).is_err());
    assert!(ours(header, &[], c.bounds).is_err());
    let raw: Vec<u8> = (0..c.bounds.size.area() * header.channels.bytes_per_pixel)
        .map(|i| i as u8)
        .collect();
    assert_eq!(ours(header, &raw, c.bounds).unwrap(), raw);
    let mut subsampled = header.clone();
    subsampled.channels.list[0].sampling = Vec2(2, 2);
    assert!(!handles(&subsampled));
    assert!(handles(header));
}
