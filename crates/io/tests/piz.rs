//! `hdrtm_io::exr::piz` against the `exr` crate's PIZ decompressor: the same bytes for every
//! PIZ chunk of the corpus and of random images the crate writes (half, float and uint
//! channels, scanlines and tiles, smooth, noisy, constant and few-valued content), and an
//! error, never a panic, for corrupt chunks. The Huffman stage's two lanes against one: the
//! same symbols from every split of a long stream, and the same symbols or error for corrupt
//! streams.
//!
//! The crate returns native-endian bytes and `piz` little-endian ones: the comparisons run
//! on little-endian machines.
#![cfg(target_endian = "little")]

mod common;

use common::chunks::{self, CodecChunk, Rng};
use exr::meta::MetaData;
use exr::prelude::*;
use hdrtm_io::exr::piz;

/// Decodes every PIZ chunk of `file` both ways and asserts the same bytes; returns how many.
fn assert_same_as_the_crate(file: &[u8], what: &str) -> usize {
    chunks::assert_same_as_the_crate(file, &[Compression::PIZ], what, piz::decompress)
}

/// [`chunks::assert_wanted_lines_as_the_crate`] for PIZ.
fn wanted_lines_as_the_crate(file: &[u8], what: &str, rng: &mut Rng) -> usize {
    let codecs = [Compression::PIZ];
    chunks::assert_wanted_lines_as_the_crate(file, &codecs, what, rng, piz::decompress_lines)
}

#[test]
fn every_piz_chunk_of_the_corpus_decodes_as_the_crate_decodes_it() {
    let Some(count) = chunks::corpus_same_as_the_crate(&[Compression::PIZ], piz::decompress) else {
        return;
    };
    // comp_piz.exr and the PIZ images of openexr-images at least.
    assert!(count >= 2, "only {count} PIZ files in the corpus");
    // And with some lines wanted (pass 1's decoding).
    let mut rng = Rng(0x1b87_3593);
    for (name, bytes) in chunks::corpus_exr_files().expect("the corpus, found above") {
        wanted_lines_as_the_crate(&bytes, &name, &mut rng);
    }
}

#[derive(Clone, Copy, Debug)]
enum Content {
    /// A gradient with a little noise (many close values: the 14-bit wavelet, long runs).
    Smooth,
    /// Random bits (all 16-bit values: the 16-bit wavelet, long Huffman codes).
    Noisy,
    /// One value everywhere (a table of one symbol and the run-length symbol).
    Constant,
    /// Three values (a tiny table).
    Few,
}

/// 32-bit samples of one channel: `n` values of `content`, whose 16-bit halves PIZ codes.
fn samples(rng: &mut Rng, content: Content, w: usize, h: usize) -> Vec<u32> {
    let constant = rng.next();
    let few = [rng.next(), rng.next(), rng.next()];
    let scale = 1 + rng.below(200);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as u32, (i / w) as u32);
            match content {
                Content::Smooth => 0x3c00 + (x + 2 * y) * scale + rng.below(4),
                Content::Noisy => rng.next(),
                Content::Constant => constant,
                Content::Few => few[rng.below(3) as usize],
            }
        })
        .collect()
}

fn random_image(rng: &mut Rng) -> (Vec<u8>, String) {
    let (w, h) = (1 + rng.below(70) as usize, 1 + rng.below(40) as usize);
    let content = [
        Content::Smooth,
        Content::Noisy,
        Content::Constant,
        Content::Few,
    ][rng.below(4) as usize];
    let count = 1 + rng.below(4) as usize;
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    let mut kinds = Vec::new();
    for c in 0..count {
        let v = samples(rng, content, w, h);
        let kind = rng.below(3);
        kinds.push(["f16", "f32", "u32"][kind as usize]);
        let data = match kind {
            0 => FlatSamples::F16(v.iter().map(|&b| f16::from_bits(b as u16)).collect()),
            1 => FlatSamples::F32(v.iter().map(|&b| f32::from_bits(b)).collect()),
            _ => FlatSamples::U32(v),
        };
        list.push(AnyChannel::new(["A", "B", "G", "R"][c], data));
    }
    let blocks = if rng.below(2) == 0 {
        Blocks::ScanLines
    } else {
        Blocks::Tiles(Vec2(1 + rng.below(40) as usize, 1 + rng.below(40) as usize))
    };
    let what = format!("{w}×{h} {content:?} {kinds:?} {blocks:?}");
    let file = chunks::write_exr(Vec2(w, h), Compression::PIZ, blocks, list);
    (file, what)
}

#[test]
fn random_images_the_crate_writes_decode_as_the_crate_decodes_them() {
    let mut rng = Rng(0x2545_f491);
    let mut chunks = 0;
    for _ in 0..600 {
        let (file, what) = random_image(&mut rng);
        chunks += assert_same_as_the_crate(&file, &what);
        wanted_lines_as_the_crate(&file, &what, &mut rng);
        // The Huffman table DWA uses, whose entries decode two codes where they fit: runs
        // next to short codes, long codes, tables of one symbol.
        let paired = piz::decompress_paired;
        chunks::assert_same_as_the_crate(&file, &[Compression::PIZ], &what, paired);
    }
    // Chunks that do not compress (most noisy ones) are stored raw and not compared.
    assert!(chunks > 150, "{chunks} chunks compared");
}

/// The random images of the test above and the corpus (the first test) are checked with some
/// lines wanted there; here the sequence frames' layout (lines of 1920 halves, 32 to a chunk).
#[test]
fn only_the_wanted_lines_decode_as_the_crate_decodes_them() {
    let mut rng = Rng(0x1b87_3593);
    let (w, h) = (1920, 96);
    let list = ["B", "G", "R"]
        .iter()
        .map(|name| {
            let v = samples(&mut rng, Content::Smooth, w, h);
            let halves = v.iter().map(|&b| f16::from_bits(b as u16)).collect();
            AnyChannel::new(*name, FlatSamples::F16(halves))
        })
        .collect();
    let file = chunks::write_exr(Vec2(w, h), Compression::PIZ, Blocks::ScanLines, list);
    assert_eq!(wanted_lines_as_the_crate(&file, "1920 × 96", &mut rng), 3);
}

/// One 300 × 64 tile of a ramp through 19 200 distinct half values: dense indices past 2¹⁴,
/// the 16-bit wavelet; and the same ramp in the low halves of float samples.
#[test]
fn a_tile_of_more_than_16384_values_decodes_as_the_crate_decodes_it() {
    let (w, h) = (300, 64);
    let ramp: Vec<u32> = (0..(w * h) as u32).map(|i| 0x0400 + i * 2).collect();
    for f32s in [false, true] {
        let data = if f32s {
            FlatSamples::F32(
                ramp.iter()
                    .map(|&b| f32::from_bits(b | 0x3f80_0000))
                    .collect(),
            )
        } else {
            FlatSamples::F16(ramp.iter().map(|&b| f16::from_bits(b as u16)).collect())
        };
        let channels = SmallVec::from_vec(vec![AnyChannel::new("Y", data)]);
        let file = chunks::write_exr(
            Vec2(w, h),
            Compression::PIZ,
            Blocks::Tiles(Vec2(w, h)),
            channels,
        );
        assert_eq!(assert_same_as_the_crate(&file, "ramp"), 1);
    }
}

/// A real chunk: 64 × 16 smooth halves in 3 channels and a float channel of three values
/// (values close together: spread ones would make the bitmap, and the chunk, stored raw).
fn real_chunk() -> (MetaData, CodecChunk) {
    let (w, h) = (64, 16);
    let mut rng = Rng(7);
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in ["B", "G", "R"] {
        let v: Vec<u32> = (0..w * h)
            .map(|i| 0x3c00 + (i % w + 4 * (i / w)) as u32 + rng.below(2))
            .collect();
        list.push(AnyChannel::new(
            name,
            FlatSamples::F16(v.iter().map(|&b| f16::from_bits(b as u16)).collect()),
        ));
    }
    let z = (0..w * h).map(|_| [1.0, 2.0, 3.0][rng.below(3) as usize]);
    list.push(AnyChannel::new("Z", FlatSamples::F32(z.collect())));
    let file = chunks::write_exr(Vec2(w, h), Compression::PIZ, Blocks::ScanLines, list);
    let (meta, mut chunks) = chunks::codec_chunks(&file, &[Compression::PIZ]);
    assert_eq!(chunks.len(), 1, "one compressed chunk");
    (meta, chunks.remove(0))
}

/// Where the Huffman section of a PIZ chunk starts (after the bitmap and its length field).
fn huffman_start(compressed: &[u8]) -> usize {
    let min = usize::from(u16::from_le_bytes([compressed[0], compressed[1]]));
    let max = usize::from(u16::from_le_bytes([compressed[2], compressed[3]]));
    4 + if min <= max { max - min + 1 } else { 0 } + 4
}

/// A chunk of many codes: 32 lines of 512 halves in 3 channels, alternating smooth grain and
/// flat bands of 32 pixels, whose wavelet differences are long runs of zeros; with its
/// symbol count and its Huffman section.
fn long_chunk() -> (usize, Vec<u8>) {
    let (w, h) = (512, 32);
    let mut rng = Rng(11);
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in ["B", "G", "R"] {
        let v: Vec<u16> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let grain = if (x / 32) % 2 == 0 { 0 } else { rng.below(9) };
                (0x3c00 + x / 4 + y + grain as usize) as u16
            })
            .collect();
        let v = v.into_iter().map(f16::from_bits).collect();
        list.push(AnyChannel::new(name, FlatSamples::F16(v)));
    }
    let file = chunks::write_exr(Vec2(w, h), Compression::PIZ, Blocks::ScanLines, list);
    let (_, mut chunks) = chunks::codec_chunks(&file, &[Compression::PIZ]);
    assert_eq!(chunks.len(), 1, "one compressed chunk");
    let c = chunks.remove(0).compressed;
    (w * h * 3, c[huffman_start(&c)..].to_vec())
}

/// The coded bits of a Huffman section (its fourth 32-bit field).
fn coded_bits(huffman: &[u8]) -> u64 {
    u64::from(u32::from_le_bytes(huffman[12..16].try_into().unwrap()))
}

#[test]
fn two_lanes_decode_as_one_from_every_split() {
    let (len, huffman) = long_chunk();
    let bits = coded_bits(&huffman);
    // The decoders split streams of 2¹⁵ bits and more.
    assert!(bits > 1 << 15, "{bits} bits");
    for paired in [false, true] {
        let (serial, met) = piz::huffman_lanes(&huffman, len, None, paired).unwrap();
        assert!(!met);
        // Every bit around the middle (where the decoders split), every 61st elsewhere, and
        // both ends.
        let middle = bits / 2 - 500..bits / 2 + 500;
        let splits: Vec<u64> = (1..bits)
            .step_by(61)
            .chain(middle)
            .chain([bits - 1])
            .collect();
        let mut missed = Vec::new();
        for &split in &splits {
            let (two, met) = piz::huffman_lanes(&huffman, len, Some(split), paired).unwrap();
            assert!(
                two == serial,
                "split at bit {split} of {bits} (paired {paired})"
            );
            if !met {
                missed.push(split);
            }
        }
        // The lanes met (the second lane's symbols were used) from every split but a few in
        // the last bits, where the second lane ends before the first reaches it.
        let last = bits - 256;
        assert!(
            missed.iter().all(|&m| m > last),
            "the lanes did not meet from bits {missed:?} of {bits} (paired {paired})"
        );
    }
}

#[test]
fn corrupt_streams_fail_or_decode_in_two_lanes_as_in_one() {
    let (len, huffman) = long_chunk();
    let bits = coded_bits(&huffman);
    let mut rng = Rng(5);
    let (mut errors, mut changed) = (0, 0);
    let (serial, _) = piz::huffman_lanes(&huffman, len, None, false).unwrap();
    for _ in 0..300 {
        let mut bytes = huffman.clone();
        // Flips past the section's header: in the code lengths or the coded bits.
        for _ in 0..1 + rng.below(3) {
            let i = 20 + rng.below(bytes.len() as u32 - 20) as usize;
            bytes[i] ^= 1 << rng.below(8);
        }
        let one = piz::huffman_lanes(&bytes, len, None, false);
        let split = bits / 4 + u64::from(rng.below(bits as u32 / 2));
        let two = piz::huffman_lanes(&bytes, len, Some(split), false);
        match (&one, &two) {
            (Ok((a, _)), Ok((b, _))) => {
                assert!(a == b, "split at bit {split}");
                changed += usize::from(*a != serial);
            }
            (Err(a), Err(b)) => {
                assert_eq!(a.to_string(), b.to_string(), "split at bit {split}");
                errors += 1;
            }
            _ => panic!(
                "split at bit {split}: one lane {:?}, two {:?}",
                one.is_ok(),
                two.is_ok()
            ),
        }
    }
    // Both kinds were tried: flips that break the stream and flips that change symbols.
    assert!(
        errors > 50 && changed > 10,
        "{errors} errors, {changed} changed"
    );
}

#[test]
fn every_truncation_of_a_chunk_is_an_error() {
    let (meta, c) = real_chunk();
    chunks::assert_every_truncation_is_an_error(&meta.headers[0], &c, piz::decompress);
}

#[test]
fn byte_flips_never_panic_and_a_success_has_the_block_size() {
    let (meta, c) = real_chunk();
    let (errors, _) = chunks::flip_bits(&meta.headers[0], &c, piz::decompress, 99);
    // Flips in the Huffman data mostly break the code or the symbol count.
    assert!(errors > 500, "{errors} errors");
}

#[test]
fn bad_headers_bit_counts_and_sizes_are_errors() {
    let (meta, c) = real_chunk();
    let header = &meta.headers[0];
    let good = &c.compressed;
    let h = huffman_start(good);
    let with = |at: usize, value: u32| {
        let mut b = good.clone();
        b[at..at + 4].copy_from_slice(&value.to_le_bytes());
        piz::decompress(header, &b, c.bounds)
    };
    let nbits = u32::from_le_bytes(good[h + 12..h + 16].try_into().unwrap());
    // A bit count beyond the data, or short of it (symbols missing).
    assert!(with(h + 12, nbits + 8).is_err());
    assert!(with(h + 12, u32::MAX).is_err());
    assert!(with(h + 12, nbits - 1).is_err());
    assert!(with(h + 12, nbits / 2).is_err());
    // Symbol ranges beyond 2¹⁶ or reversed.
    assert!(with(h, 70_000).is_err());
    assert!(with(h + 4, 70_000).is_err());
    assert!(with(h, 65_536).is_err());
    // A bitmap range past its 8192 bytes.
    let mut b = good.clone();
    b[2..4].copy_from_slice(&9000u16.to_le_bytes());
    assert!(piz::decompress(header, &b, c.bounds).is_err());
    // The block one line shorter or longer, or one pixel narrower.
    for (dx, dy) in [(0, -1), (0, 1), (-1, 0)] {
        let mut bounds = c.bounds;
        bounds.size = Vec2(
            (bounds.size.x() as i64 + dx) as usize,
            (bounds.size.y() as i64 + dy) as usize,
        );
        assert!(piz::decompress(header, good, bounds).is_err(), "{bounds:?}");
    }
    // An empty chunk.
    assert!(piz::decompress(header, &[], c.bounds).is_err());
}
