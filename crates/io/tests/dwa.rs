//! `hdrtm_io::exr::dwa` against the `exr` crate's DWA decompressor: the same bytes for every
//! DWAA and DWAB chunk of the corpus and of random images the crate writes, and an error,
//! never a panic, for corrupt chunks.
//!
//! The crate returns native-endian bytes and `dwa` little-endian ones: the comparisons run
//! on little-endian machines.
#![cfg(target_endian = "little")]

mod common;

use common::chunks::{self, Rng};
use exr::prelude::*;
use hdrtm_io::exr::dwa;

const DWAS: [Compression; 2] = [Compression::DWAA(None), Compression::DWAB(None)];

fn assert_same_as_the_crate(file: &[u8], what: &str) -> usize {
    chunks::assert_same_as_the_crate(file, &DWAS, what, dwa::decompress)
}

#[test]
fn every_dwa_chunk_of_the_corpus_decodes_as_the_crate_decodes_it() {
    let Some(count) = chunks::corpus_same_as_the_crate(&DWAS, dwa::decompress) else {
        return;
    };
    // exr_compression/comp_dwaa_v2.exr and comp_dwab_v2.exr.
    assert!(count >= 2, "only {count} DWA files in the corpus");
}

#[derive(Clone, Copy, Debug)]
enum Content {
    /// A gradient with a little noise: few AC coefficients, some blocks DC only.
    Smooth,
    /// Random halves (finite): every coefficient stored.
    Noisy,
    /// One value everywhere: DC-only blocks.
    Constant,
    /// Positive and negative values around zero, and above 1 (the curve's two branches).
    Signed,
}

fn sample(rng: &mut Rng, content: Content, constant: f32, x: usize, y: usize) -> f32 {
    match content {
        Content::Smooth => 0.2 + 0.01 * (x + 2 * y) as f32 + 0.001 * rng.below(4) as f32,
        Content::Noisy => {
            let v = f16::from_bits(rng.next() as u16);
            if v.is_finite() {
                v.to_f32()
            } else {
                1.0
            }
        }
        Content::Constant => constant,
        Content::Signed => (rng.below(4001) as f32 - 2000.0) / 300.0,
    }
}

/// Channel sets that reach every scheme: a colour triplet (R, G, B), RLE alpha, lossy
/// channels outside a triplet (Y, and BY with the crate's pLinear flag), a triplet under a
/// layer prefix, and unknown channels (Z, and lossy names with uint samples).
const SETS: [&[(&str, u8)]; 7] = [
    &[("R", 0), ("G", 0), ("B", 0)],
    &[("A", 0), ("B", 0), ("G", 0), ("R", 0)],
    &[("Y", 0)],
    &[("BY", 0), ("RY", 0), ("Y", 0)],
    &[("B", 1), ("G", 1), ("R", 1), ("Z", 1)],
    &[
        ("diffuse.B", 0),
        ("diffuse.G", 0),
        ("diffuse.R", 0),
        ("G", 0),
    ],
    &[("A", 1), ("R", 2), ("Y", 0), ("Z", 0)],
];

fn random_image(rng: &mut Rng) -> (Vec<u8>, String) {
    let (w, h) = (1 + rng.below(45) as usize, 1 + rng.below(70) as usize);
    let content = [
        Content::Smooth,
        Content::Noisy,
        Content::Constant,
        Content::Signed,
    ][rng.below(4) as usize];
    let level = [None, Some(5.0), Some(45.0), Some(400.0)][rng.below(4) as usize];
    let compression = if rng.below(2) == 0 {
        Compression::DWAA(level)
    } else {
        Compression::DWAB(level)
    };
    let set = SETS[rng.below(SETS.len() as u32) as usize];
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for &(name, kind) in set {
        let constant = rng.below(1000) as f32 / 100.0;
        let v: Vec<f32> = (0..w * h)
            .map(|i| sample(rng, content, constant, i % w, i / w))
            .collect();
        let data = match kind {
            0 => FlatSamples::F16(v.iter().map(|&x| f16::from_f32(x)).collect()),
            1 => FlatSamples::F32(v),
            _ => FlatSamples::U32(v.iter().map(|&x| x.to_bits()).collect()),
        };
        list.push(AnyChannel::new(name, data));
    }
    let blocks = if rng.below(2) == 0 {
        Blocks::ScanLines
    } else {
        Blocks::Tiles(Vec2(1 + rng.below(40) as usize, 1 + rng.below(40) as usize))
    };
    let what = format!("{w}×{h} {compression:?} {content:?} {set:?} {blocks:?}");
    (
        chunks::write_exr(Vec2(w, h), compression, blocks, list),
        what,
    )
}

#[test]
fn random_images_the_crate_writes_decode_as_the_crate_decodes_them() {
    let mut rng = Rng(0x2545_f491);
    let mut compared = 0;
    for _ in 0..500 {
        let (file, what) = random_image(&mut rng);
        compared += assert_same_as_the_crate(&file, &what);
    }
    assert!(compared > 400, "{compared} chunks compared");
}

/// A real chunk: 37 × 32 pixels (a partial block column at the right) of R, G, B halves
/// with texture, RLE alpha and a float channel the rules do not know.
fn real_chunk() -> (exr::meta::MetaData, chunks::CodecChunk) {
    let (w, h) = (37, 32);
    let mut rng = Rng(7);
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in ["B", "G", "R"] {
        let v: Vec<f16> = (0..w * h)
            .map(|i| {
                f16::from_f32(0.3 + 0.02 * ((i % w) as f32).sin() + 0.01 * rng.below(5) as f32)
            })
            .collect();
        list.push(AnyChannel::new(name, FlatSamples::F16(v)));
    }
    let a = (0..w * h).map(|i| f16::from_f32(if i % 7 < 3 { 1.0 } else { 0.5 }));
    list.push(AnyChannel::new("A", FlatSamples::F16(a.collect())));
    let z = (0..w * h).map(|i| i as f32 * 0.5);
    list.push(AnyChannel::new("Z", FlatSamples::F32(z.collect())));
    let file = chunks::write_exr(Vec2(w, h), Compression::DWAA(None), Blocks::ScanLines, list);
    let (meta, mut found) = chunks::codec_chunks(&file, &DWAS);
    assert_eq!(found.len(), 1, "one compressed chunk");
    (meta, found.remove(0))
}

#[test]
fn every_truncation_of_a_chunk_is_an_error() {
    let (meta, c) = real_chunk();
    chunks::assert_every_truncation_is_an_error(&meta.headers[0], &c, dwa::decompress);
}

#[test]
fn byte_flips_never_panic_and_a_success_has_the_block_size() {
    let (meta, c) = real_chunk();
    let (errors, changed) = chunks::flip_bits(&meta.headers[0], &c, dwa::decompress, 5);
    // Most bytes are compressed data (zlib's checksum or the Huffman code catches a flip);
    // some are counters or rules.
    assert!(errors > 2000, "{errors} of 3000 flips were errors");
    assert!(changed > 2900, "{changed} of 3000 flips changed the output");
}

#[test]
fn a_larger_block_than_the_data_is_an_error_and_subsampling_is_left_to_the_crate() {
    let (meta, c) = real_chunk();
    chunks::assert_edges(&meta.headers[0], &c, dwa::decompress, dwa::handles, 8);
}

/// OpenEXR's ZIP predictor, as its writers apply it before zlib: even bytes, then odd ones,
/// as running differences plus 128.
fn predict(bytes: &[u8]) -> Vec<u8> {
    let mut t: Vec<u8> = bytes.iter().step_by(2).copied().collect();
    t.extend(bytes.iter().skip(1).step_by(2));
    let mut d = t.clone();
    for i in 1..t.len() {
        d[i] = t[i].wrapping_sub(t[i - 1]).wrapping_add(128);
    }
    d
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut c = libdeflater::Compressor::new(libdeflater::CompressionLvl::default());
    let mut out = vec![0; c.zlib_compress_bound(bytes.len())];
    let n = c.zlib_compress(bytes, &mut out).unwrap();
    out.truncate(n);
    out
}

/// Chunks written by hand, in what the crate's writer never produces: version 1 (no stored
/// rules: the legacy table, case-insensitive, here a lossy "y"), AC values zlib-compressed
/// instead of Huffman-coded, and blocks whose only AC value is a stored zero (a full inverse
/// DCT, not the DC-only shortcut). Their DC values run through every half, so that the
/// DC-only transform's rounding and the transfer table are compared on all 2¹⁶ values.
#[test]
fn every_dc_value_of_hand_written_version_1_chunks_decodes_as_the_crate_decodes_it() {
    let (w, h) = (8 * 2048, 8);
    let y = FlatSamples::F16(vec![f16::ONE; w * h]);
    let list = SmallVec::from_vec(vec![AnyChannel::new("y", y)]);
    let file = chunks::write_exr(Vec2(w, h), Compression::DWAA(None), Blocks::ScanLines, list);
    let meta = exr::meta::MetaData::read_from_buffered(&file[..], false).unwrap();
    let header = &meta.headers[0];
    assert!(
        !header.channels.list[0].quantize_linearly,
        "y goes through the table"
    );
    let bounds = IntegerBounds::new(Vec2(0, 0), Vec2(w, h));
    let mut full = 0;
    for part in 0..32u32 {
        let dc: Vec<u8> = (0..2048u32)
            .flat_map(|i| ((part * 2048 + i) as u16).to_le_bytes())
            .collect();
        let ac: Vec<u16> = (0..2048u32)
            .flat_map(|i| {
                if i % 3 == 2 {
                    vec![0x0000, 0xff00]
                } else {
                    vec![0xff00]
                }
            })
            .collect();
        full += ac.len() - 2048;
        let ac_bytes: Vec<u8> = ac.iter().flat_map(|v| v.to_le_bytes()).collect();
        let (acz, dcz) = (zlib(&ac_bytes), zlib(&predict(&dc)));
        let counters: [u64; 11] = [
            1,
            0,
            0,
            acz.len() as u64,
            dcz.len() as u64,
            0,
            0,
            0,
            ac.len() as u64,
            2048,
            1,
        ];
        let mut chunk: Vec<u8> = counters.iter().flat_map(|c| c.to_le_bytes()).collect();
        chunk.extend(&acz);
        chunk.extend(&dcz);
        let ours = dwa::decompress(header, &chunk, bounds).unwrap();
        let theirs = header
            .compression
            .decompress_image_section_from_le(header, chunk, bounds, false)
            .unwrap();
        assert!(
            ours == theirs,
            "a DC value in {}..{}",
            part * 2048,
            (part + 1) * 2048
        );
    }
    assert_eq!(full, 32 * 682, "blocks with a stored zero");
}
