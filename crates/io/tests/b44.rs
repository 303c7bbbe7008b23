//! `hdrtm_io::exr::b44` against the `exr` crate's B44 decompressor: the same bytes for every
//! B44 and B44A chunk of the corpus and of random images the crate writes (half, float and
//! uint channels, scanlines and tiles of every size modulo 4, smooth, noisy, constant and
//! signed content), and an error, never a panic, for corrupt chunks.
//!
//! The crate returns native-endian bytes and `b44` little-endian ones: the comparisons run
//! on little-endian machines.
#![cfg(target_endian = "little")]

mod common;

use common::chunks::{self, Rng};
use exr::prelude::*;
use hdrtm_io::exr::b44;

const B44S: [Compression; 2] = [Compression::B44, Compression::B44A];

fn assert_same_as_the_crate(file: &[u8], what: &str) -> usize {
    chunks::assert_same_as_the_crate(file, &B44S, what, b44::decompress)
}

/// [`chunks::assert_wanted_lines_as_the_crate`] for B44 and B44A.
fn wanted_lines_as_the_crate(file: &[u8], what: &str, rng: &mut Rng) -> usize {
    chunks::assert_wanted_lines_as_the_crate(file, &B44S, what, rng, b44::decompress_lines)
}

#[test]
fn every_b44_chunk_of_the_corpus_decodes_as_the_crate_decodes_it() {
    let Some(count) = chunks::corpus_same_as_the_crate(&B44S, b44::decompress) else {
        return;
    };
    // openexr-images/ScanLines/Cannon.exr at least (the corpus's other B44 files have
    // subsampled chroma, which the crate decodes).
    assert!(count >= 1, "only {count} B44 files in the corpus");
    let mut rng = Rng(0x85eb_ca6b);
    for (name, bytes) in chunks::corpus_exr_files().expect("the corpus, found above") {
        wanted_lines_as_the_crate(&bytes, &name, &mut rng);
    }
}

#[derive(Clone, Copy, Debug)]
enum Content {
    /// A gradient of positive halves with a little noise: small differences, 14-byte blocks.
    Smooth,
    /// Random bits: every shift, NaNs and infinities, differences that wrap.
    Noisy,
    /// One value everywhere: B44A's 3-byte blocks.
    Constant,
    /// Positive and negative values around zero: the ordered form's two branches.
    Signed,
}

fn sample(rng: &mut Rng, content: Content, constant: u32, x: u32, y: u32) -> u32 {
    match content {
        Content::Smooth => 0x3c00 + (x + 2 * y) * 3 + rng.below(4),
        Content::Noisy => rng.next(),
        Content::Constant => constant,
        Content::Signed => {
            let v = 0x2000 + rng.below(0x1000) + x;
            if rng.below(2) == 0 {
                v | 0x8000
            } else {
                v
            }
        }
    }
}

fn random_image(rng: &mut Rng) -> (Vec<u8>, String) {
    let (w, h) = (1 + rng.below(45) as usize, 1 + rng.below(70) as usize);
    let content = [
        Content::Smooth,
        Content::Noisy,
        Content::Constant,
        Content::Signed,
    ][rng.below(4) as usize];
    let compression = B44S[rng.below(2) as usize];
    let count = 1 + rng.below(4) as usize;
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    let mut kinds = Vec::new();
    for c in 0..count {
        let constant = rng.next();
        let v: Vec<u32> = (0..w * h)
            .map(|i| sample(rng, content, constant, (i % w) as u32, (i / w) as u32))
            .collect();
        // Mostly halves, which B44 compresses; floats and uints are stored raw inside it.
        let kind = [0, 0, 0, 1, 2][rng.below(5) as usize];
        kinds.push(["f16", "f32", "u32"][kind]);
        let data = match kind {
            0 => FlatSamples::F16(v.iter().map(|&b| f16::from_bits(b as u16)).collect()),
            1 => FlatSamples::F32(v.iter().map(|&b| f32::from_bits(b)).collect()),
            _ => FlatSamples::U32(v),
        };
        // The crate flags A as pLinear (a name it does not know as colour): both kinds.
        list.push(AnyChannel::new(["A", "B", "G", "R"][c], data));
    }
    let blocks = if rng.below(2) == 0 {
        Blocks::ScanLines
    } else {
        Blocks::Tiles(Vec2(1 + rng.below(20) as usize, 1 + rng.below(20) as usize))
    };
    let what = format!("{w}×{h} {compression:?} {content:?} {kinds:?} {blocks:?}");
    (
        chunks::write_exr(Vec2(w, h), compression, blocks, list),
        what,
    )
}

#[test]
fn random_images_the_crate_writes_decode_as_the_crate_decodes_them() {
    let mut rng = Rng(0x9e37_79b9);
    let mut compared = 0;
    let mut flat = 0;
    for _ in 0..600 {
        let (file, what) = random_image(&mut rng);
        compared += assert_same_as_the_crate(&file, &what);
        // Pass 1's decoding: the blocks of four lines with no wanted line skipped.
        wanted_lines_as_the_crate(&file, &what, &mut rng);
        flat += flat_chunks(&file);
    }
    assert!(compared > 300, "{compared} chunks compared");
    assert!(flat > 10, "{flat} chunks with 3-byte flat blocks");
}

/// Chunks of `file` shorter than 14 bytes for every block of their half channels (plus the
/// raw bytes of the others): chunks that hold 3-byte flat blocks.
fn flat_chunks(file: &[u8]) -> usize {
    let (meta, found) = chunks::codec_chunks(file, &B44S);
    found
        .iter()
        .filter(|c| {
            let (w, h) = (c.bounds.size.x(), c.bounds.size.y());
            let full: usize = meta.headers[c.layer]
                .channels
                .list
                .iter()
                .map(|ch| match ch.sample_type {
                    SampleType::F16 => w.div_ceil(4) * h.div_ceil(4) * 14,
                    _ => w * h * 4,
                })
                .sum();
            c.compressed.len() < full
        })
        .count()
}

/// A real chunk: 37 × 32 halves (a partial block column at the right) in three channels
/// and a float channel stored raw inside it.
fn real_chunk() -> (exr::meta::MetaData, chunks::CodecChunk) {
    let (w, h) = (37, 32);
    let mut rng = Rng(11);
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in ["B", "G", "R"] {
        let v: Vec<f16> = (0..w * h)
            .map(|i| f16::from_bits(0x3c00 + (i % w + 3 * (i / w)) as u16 + rng.below(8) as u16))
            .collect();
        list.push(AnyChannel::new(name, FlatSamples::F16(v)));
    }
    let z = (0..w * h).map(|i| i as f32 * 0.5);
    list.push(AnyChannel::new("Z", FlatSamples::F32(z.collect())));
    let file = chunks::write_exr(Vec2(w, h), Compression::B44, Blocks::ScanLines, list);
    let (meta, mut found) = chunks::codec_chunks(&file, &B44S);
    assert_eq!(found.len(), 1, "one compressed chunk");
    (meta, found.remove(0))
}

#[test]
fn every_truncation_of_a_chunk_is_an_error() {
    let (meta, c) = real_chunk();
    chunks::assert_every_truncation_is_an_error(&meta.headers[0], &c, b44::decompress);
}

#[test]
fn byte_flips_never_panic_and_a_success_has_the_block_size() {
    let (meta, c) = real_chunk();
    let (_, changed) = chunks::flip_bits(&meta.headers[0], &c, b44::decompress, 5);
    // Every bit of a block is a value bit, so a flip changes the output, or (a 14-byte
    // block turned into a 3-byte one, the blocks after it shifted) runs out of data.
    assert!(changed > 2900, "{changed} of 3000 flips changed the output");
}

#[test]
fn a_larger_block_than_the_data_is_an_error_and_subsampling_is_left_to_the_crate() {
    let (meta, c) = real_chunk();
    chunks::assert_edges(&meta.headers[0], &c, b44::decompress, b44::handles, 4);
}

/// OpenEXR's table for pLinear channels, on every half value: 32 chunks of 2048 flat blocks
/// (one value each, in B44's ordered form) of a pLinear channel, decoded both ways.
#[test]
fn every_half_value_of_a_plinear_channel_decodes_as_the_crate_decodes_it() {
    let (w, h) = (1024, 32);
    let ones = FlatSamples::F16(vec![f16::ONE; w * h]);
    let list = SmallVec::from_vec(vec![AnyChannel::new("A", ones)]);
    let file = chunks::write_exr(Vec2(w, h), Compression::B44, Blocks::ScanLines, list);
    let (meta, _) = chunks::codec_chunks(&file, &B44S);
    let header = &meta.headers[0];
    assert!(header.channels.list[0].quantize_linearly, "A is pLinear");
    let bounds = IntegerBounds::new(Vec2(0, 0), Vec2(w, h));
    for part in 0..32u32 {
        let compressed: Vec<u8> = (0..2048u32)
            .flat_map(|i| {
                let v = (part * 2048 + i) as u16;
                let ordered = if v & 0x8000 != 0 { !v } else { v | 0x8000 };
                let [a, b] = ordered.to_be_bytes();
                [a, b, 0xfc]
            })
            .collect();
        let ours = b44::decompress(header, &compressed, bounds).unwrap();
        let theirs = header
            .compression
            .decompress_image_section_from_le(header, compressed, bounds, false)
            .unwrap();
        assert!(
            ours == theirs,
            "a value in {}..{}",
            part * 2048,
            (part + 1) * 2048
        );
    }
}
