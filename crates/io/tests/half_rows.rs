//! `RowReader::read_rest_half`, which decodes a picture straight into the `f16` buffer held
//! between two passes: every value must be the one the `f32` rows give, converted to `f16`
//! (exactly the file's value for half data), on the corpus's OpenEXR files and on files the
//! `exr` crate writes with every compression, scanlines and tiles that do not divide the
//! picture, RGB, RGBA, missing and luminance-only channels, half, float and mixed channels
//! (NaNs compare as NaNs: their payloads are the file's when copied). And
//! `RowReader::read_rows`, which decodes whole chunks straight into a run of rows: the rows
//! `read_row` gives, from any start and for any count.

mod common;

use common::chunks::{self, Rng};
use exr::prelude::*;
use half::slice::HalfFloatSliceExt;
use hdrtm_io::{OpenOptions, RowReader};
use std::sync::Arc;

fn open(bytes: &[u8]) -> Box<dyn RowReader> {
    hdrtm_io::open_bytes(Arc::from(bytes), "<test>".as_ref(), &OpenOptions::default()).unwrap()
}

/// Every row through `read_row`, as `f16` bits.
fn by_rows(bytes: &[u8]) -> Vec<u16> {
    let mut reader = open(bytes);
    let (row_len, height) = (reader.info().row_len(), reader.info().height);
    let mut row = vec![0f32; row_len];
    let mut out = vec![half::f16::ZERO; row_len * height];
    for dst in out.chunks_exact_mut(row_len.max(1)) {
        reader.read_row(&mut row).unwrap();
        dst.convert_from_f32_slice(&row);
    }
    out.iter().map(|v| v.to_bits()).collect()
}

/// The rows after the first `skip` (read with `read_row`) through `read_rest_half`, as bits,
/// and the rows reported as decoded.
fn by_rest(bytes: &[u8], skip: usize) -> (Vec<u16>, Vec<usize>) {
    let mut reader = open(bytes);
    let (row_len, height) = (reader.info().row_len(), reader.info().height);
    let mut row = vec![0f32; row_len];
    for _ in 0..skip {
        reader.read_row(&mut row).unwrap();
    }
    let mut out = vec![half::f16::ZERO; row_len * (height - skip)];
    let mut reported = Vec::new();
    reader
        .read_rest_half(&mut out, &mut |rows| reported.push(rows))
        .unwrap();
    // Nothing is left to read.
    assert!(reader.read_row(&mut row).is_err() || row_len == 0);
    (out.iter().map(|v| v.to_bits()).collect(), reported)
}

/// A half NaN: its payload is the file's through `read_rest_half` and quieted through `f32`
/// (the corpus's `AllHalfValues` has signalling ones); a NaN either way.
fn is_nan(bits: u16) -> bool {
    bits & 0x7c00 == 0x7c00 && bits & 0x03ff != 0
}

fn assert_same(bytes: &[u8], what: &str) {
    let rows = by_rows(bytes);
    let height = open(bytes).info().height;
    let row_len = rows.len() / height.max(1);
    // From the start, within the first band, and from band boundaries (64 lines).
    for skip in [0, 1, 37, 64, 128].map(|k: usize| k.min(height)) {
        let (rest, reported) = by_rest(bytes, skip);
        let first_bad = rest
            .iter()
            .zip(&rows[skip * row_len..])
            .position(|(&a, &b)| a != b && !(is_nan(a) && is_nan(b)));
        assert_eq!(
            rest.len(),
            rows.len() - skip * row_len,
            "{what}, after {skip} rows"
        );
        assert!(
            first_bad.is_none(),
            "{what}, after {skip} rows: value {} of the rest (row {}) differs: {:#06x} for {:#06x}",
            first_bad.unwrap(),
            skip + first_bad.unwrap() / row_len.max(1),
            rest[first_bad.unwrap()],
            rows[skip * row_len + first_bad.unwrap()]
        );
        // Progress only grows and never passes the rows asked for.
        assert!(
            reported.windows(2).all(|w| w[0] < w[1]),
            "{what}: {reported:?}"
        );
        assert!(
            reported.iter().all(|&r| r <= height - skip),
            "{what}: {reported:?}"
        );
    }
}

/// A random picture of `w × h` with the named channels, each half (0), float (1) or, in a
/// mixed file, either.
fn random_file(rng: &mut Rng, w: usize, h: usize, names: &[&str], kind: u32) -> Vec<u8> {
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in names {
        // An unread D channel is float in a half file: the half channels after it start
        // 4 bytes a pixel later than their own kind would say.
        let k = match (kind, *name) {
            (0, "D") => 1,
            (2, _) => rng.below(2),
            _ => kind,
        };
        let v: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                // Smooth with noise, a few negatives and a wide range.
                let n = rng.below(1000) as f32 / 1000.0;
                (x * 0.05 + y * 0.11).sin().exp2() * (1.0 + n) * 10f32.powi((i % 7) as i32 - 3)
                    - if rng.below(50) == 0 { 0.5 } else { 0.0 }
            })
            .collect();
        let data = if k == 0 {
            FlatSamples::F16(v.iter().map(|&x| half::f16::from_f32(x)).collect())
        } else {
            FlatSamples::F32(v)
        };
        list.push(AnyChannel::new(*name, data));
    }
    let compression = [
        Compression::Uncompressed,
        Compression::RLE,
        Compression::ZIP1,
        Compression::ZIP16,
        Compression::PIZ,
        Compression::PXR24,
        Compression::B44,
        Compression::B44A,
        Compression::DWAA(None),
        Compression::DWAB(None),
    ][rng.below(10) as usize];
    let blocks = if rng.below(2) == 0 {
        Blocks::ScanLines
    } else {
        Blocks::Tiles(Vec2(1 + rng.below(40) as usize, 1 + rng.below(40) as usize))
    };
    chunks::write_exr(Vec2(w, h), compression, blocks, list)
}

/// The compression and blocks of an OpenEXR file, for messages.
fn coding(bytes: &[u8]) -> String {
    let header = &exr::meta::MetaData::read_from_buffered(bytes, false)
        .unwrap()
        .headers[0];
    format!("{:?} {:?}", header.compression, header.blocks)
}

#[test]
fn decoded_half_rows_are_the_f32_rows_converted_on_files_the_crate_writes() {
    let mut rng = Rng(0x2545_f491);
    // (The crate sorts channels by name; D and Z are read by nobody, and D, before G and R,
    // shifts where they start in a line.)
    let sets: [&[&str]; 6] = [
        &["R", "G", "B"],
        &["R", "G", "B", "A"],
        &["R", "G"],
        &["Y"],
        &["B", "G", "R", "Z"],
        &["A", "B", "D", "G", "R"],
    ];
    for i in 0..60 {
        let (w, h) = (1 + rng.below(150) as usize, 1 + rng.below(150) as usize);
        let names = sets[i % sets.len()];
        // Mostly half (the held pictures); float and mixed take the conversion.
        let kind = [0, 0, 1, 2][rng.below(4) as usize];
        let bytes = random_file(&mut rng, w, h, names, kind);
        let what = format!("file {i}: {w}×{h} {names:?} kind {kind} {}", coding(&bytes));
        assert_same(&bytes, &what);
    }
}

/// Tiles taller than the reader's window of 512 lines: the window is then one row of tiles
/// (5 here), and every tile still lands in its place, the last row of tiles cut short. Both
/// readings are checked against the values written, not only against each other.
#[test]
fn tiles_taller_than_the_line_window_are_decoded_in_place() {
    let mut rng = Rng(0x9e37_79b9);
    for compression in [Compression::ZIP1, Compression::PIZ] {
        let (w, h) = (37, 1100);
        // The crate writes channels in name order: B, G, R.
        let planes: Vec<Vec<half::f16>> = (0..3)
            .map(|_| {
                let mut v = || half::f16::from_f32(rng.below(60_000) as f32 / 7.0);
                (0..w * h).map(|_| v()).collect()
            })
            .collect();
        let list = ["B", "G", "R"]
            .iter()
            .zip(&planes)
            .map(|(name, v)| AnyChannel::new(*name, FlatSamples::F16(v.clone())))
            .collect();
        let blocks = Blocks::Tiles(Vec2(8, 600));
        let bytes = chunks::write_exr(Vec2(w, h), compression, blocks, list);
        let what = format!("{w}×{h} in 8×600 tiles, {compression:?}");
        let written: Vec<u16> = (0..w * h)
            .flat_map(|i| [2, 1, 0].map(|c| planes[c][i].to_bits()))
            .collect();
        let (rest, _) = by_rest(&bytes, 0);
        let bad = |got: &[u16]| got.iter().zip(&written).position(|(a, b)| a != b);
        assert_eq!(rest.len(), written.len(), "{what}");
        assert_eq!(
            bad(&rest),
            None,
            "{what}: read_rest_half, value (pixel × 3 + channel)"
        );
        assert_eq!(bad(&by_rows(&bytes)), None, "{what}: read_row, value");
        assert_same(&bytes, &what);
    }
}

#[test]
fn decoded_half_rows_are_the_f32_rows_converted_on_the_corpus() {
    let Some(files) = chunks::corpus_exr_files() else {
        return;
    };
    let mut count = 0;
    for (name, bytes) in files {
        // Files the reader refuses are the reader tests' business.
        if hdrtm_io::open_bytes(
            Arc::from(&bytes[..]),
            "<test>".as_ref(),
            &OpenOptions::default(),
        )
        .is_err()
        {
            continue;
        }
        assert_same(&bytes, &name);
        count += 1;
    }
    assert!(count >= 20, "only {count} corpus files read");
}

#[test]
fn a_wrong_buffer_or_a_truncated_file_is_an_error() {
    let mut rng = Rng(7);
    let bytes = random_file(&mut rng, 64, 80, &["R", "G", "B"], 0);
    let mut reader = open(&bytes);
    let row_len = reader.info().row_len();
    let mut short = vec![half::f16::ZERO; row_len * 79];
    let e = reader.read_rest_half(&mut short, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("half buffer"), "{e}");
    // A truncated PIZ file: an error naming the problem, not a panic.
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for name in ["R", "G", "B"] {
        let v = (0..300 * 200)
            .map(|i| half::f16::from_f32((i % 977) as f32 * 0.01))
            .collect();
        list.push(AnyChannel::new(name, FlatSamples::F16(v)));
    }
    let piz = chunks::write_exr(Vec2(300, 200), Compression::PIZ, Blocks::ScanLines, list);
    for cut in [piz.len() - 1, piz.len() * 3 / 4, piz.len() / 2] {
        let mut reader = open(&piz[..cut]);
        let mut out = vec![half::f16::ZERO; reader.info().row_len() * reader.info().height];
        assert!(
            reader.read_rest_half(&mut out, &mut |_| {}).is_err(),
            "cut at {cut} of {}",
            piz.len()
        );
    }
}

/// `f` on a thread of its own, which must end within a minute: a reader that waited for its
/// own jobs would hang the suite instead of failing it.
fn within_a_minute<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(60))
        .unwrap_or_else(|_| panic!("{what}: no answer within a minute"))
}

#[test]
fn the_first_bad_chunk_is_the_error_whatever_the_threads_and_a_pool_thread_reads_alone() {
    // 640 lines of 16-line ZIP chunks: 40 chunks, ten times the reader's window; or 320 tiles
    // of 16 × 16, eight a row, which go through a window of their own.
    for blocks in [Blocks::ScanLines, Blocks::Tiles(Vec2(16, 16))] {
        first_bad_chunk(blocks);
    }
}

fn first_bad_chunk(blocks: Blocks) {
    let (w, h) = (120, 640);
    let mut list = SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for (c, name) in ["B", "G", "R"].into_iter().enumerate() {
        let v = (0..w * h)
            .map(|i| half::f16::from_f32(((i * (c + 3)) % 1013) as f32 * 0.01))
            .collect();
        list.push(AnyChannel::new(name, FlatSamples::F16(v)));
    }
    let good = chunks::write_exr(Vec2(w, h), Compression::ZIP16, blocks, list);
    let rows = Arc::new(by_rows(&good));
    let (_, coded) = chunks::codec_chunks(&good, &[Compression::ZIP16]);
    let count = match blocks {
        Blocks::ScanLines => 40,
        Blocks::Tiles(_) => 320,
    };
    assert_eq!(coded.len(), count);
    // Chunk `k`'s compressed bytes: overwritten with 0xff (no zlib stream starts so: it
    // fails at once), or with the last byte of their Adler-32 flipped (it fails once all is
    // inflated).
    let spoil = |bytes: &mut Vec<u8>, k: usize, at_once: bool| {
        let data = &coded[k].compressed;
        let at = bytes
            .windows(data.len())
            .position(|win| win == &data[..])
            .expect("the chunk's bytes are in the file");
        if at_once {
            bytes[at..at + data.len()].fill(0xff);
        } else {
            bytes[at + data.len() - 1] ^= 1;
        }
    };
    let (mut first, mut both) = (good.clone(), good.clone());
    spoil(&mut first, 6, true);
    // Two bad chunks in flight together, the later one failing later, and one after them.
    spoil(&mut both, 6, true);
    spoil(&mut both, 7, false);
    spoil(&mut both, 33, true);
    let rest = |bytes: Arc<Vec<u8>>| {
        move || {
            let mut reader = open(&bytes);
            let mut out = vec![half::f16::ZERO; reader.info().row_len() * reader.info().height];
            let read = reader.read_rest_half(&mut out, &mut |_| {});
            read.map(|()| out.iter().map(|v| v.to_bits()).collect::<Vec<u16>>())
                .map_err(|e| e.to_string())
        }
    };
    let want = within_a_minute("chunk 6 spoilt", rest(Arc::new(first))).unwrap_err();
    let (good, both) = (Arc::new(good), Arc::new(both));
    for threads in [1, 2, 3] {
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap(),
        );
        // Called on a thread of the pool, as a batch of files is: with one thread, that
        // thread must run its own chunks' jobs while it waits for room in the window.
        for _ in 0..3 {
            let (p, f) = (Arc::clone(&pool), rest(Arc::clone(&both)));
            let got = within_a_minute("three chunks spoilt", move || p.install(f));
            assert_eq!(got.unwrap_err(), want, "{blocks:?}, {threads} threads");
            let (p, f) = (Arc::clone(&pool), rest(Arc::clone(&good)));
            let got = within_a_minute("the good file", move || p.install(f));
            assert!(
                got.unwrap() == *rows,
                "{blocks:?}, {threads} threads: the values differ"
            );
        }
    }
    assert!(want.contains("<test>"), "{want}");
}

/// Every row through `read_row`, as `f32` bits.
fn f32_rows(bytes: &[u8]) -> Vec<u32> {
    let mut reader = open(bytes);
    let row_len = reader.info().row_len();
    let mut out = vec![0f32; row_len * reader.info().height];
    for dst in out.chunks_exact_mut(row_len.max(1)) {
        reader.read_row(dst).unwrap();
    }
    out.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn read_rows_gives_the_rows_read_row_gives_from_any_start_for_any_count() {
    // Starts inside a band and on chunk rows, counts ending inside a chunk, on a chunk row
    // and at the last row; then the rows after them row by row, so that the reader's state
    // after a run of whole chunks is checked too. With the pass-1 pattern as well: the first
    // rows announced with a sparse grid below them.
    let mut rng = Rng(0x9e37_79b9);
    for i in 0..40 {
        let (w, h) = (1 + rng.below(90) as usize, 1 + rng.below(140) as usize);
        let kind = [0, 1, 2][rng.below(3) as usize];
        let bytes = random_file(&mut rng, w, h, &["R", "G", "B"], kind);
        let what = format!("file {i}: {w}×{h} kind {kind} {}", coding(&bytes));
        let rows = f32_rows(&bytes);
        let row_len = rows.len() / h;
        let starts = [0, 1, 16, 32, 37, 64, h / 2, h - 1].map(|k: usize| k.min(h - 1));
        for (j, &start) in starts.iter().enumerate() {
            let left = h - start;
            let count =
                [left, 1, 15, 16, 33, 64, left / 2, left.saturating_sub(1)][j].clamp(1, left);
            let mut reader = open(&bytes);
            let mut got = vec![0f32; rows.len()];
            let (before, rest) = got.split_at_mut(start * row_len);
            for r in before.chunks_exact_mut(row_len) {
                reader.read_row(r).unwrap();
            }
            let (run, after) = rest.split_at_mut(count * row_len);
            reader.read_rows(run).unwrap();
            for r in after.chunks_exact_mut(row_len) {
                reader.read_row(r).unwrap();
            }
            assert!(
                reader.read_row(&mut vec![0f32; row_len]).is_err(),
                "{what}: rows left"
            );
            let bad = got.iter().zip(&rows).position(|(a, &b)| a.to_bits() != b);
            assert!(
                bad.is_none(),
                "{what}: {count} rows from {start}: row {} differs",
                bad.unwrap_or(0) / row_len
            );
        }
        // Pass 1 with held rows: the first `held` announced, then one row in ten.
        let held = (h / 3).max(1);
        let mut reader = open(&bytes);
        reader.announce_rows(Arc::new(move |y| y < held || y % 10 == 5));
        let mut got = vec![0f32; held * row_len];
        reader.read_rows(&mut got).unwrap();
        let mut row = vec![0f32; row_len];
        for y in held..h {
            if y % 10 == 5 {
                reader.read_row(&mut row).unwrap();
                let want = &rows[y * row_len..(y + 1) * row_len];
                assert!(
                    row.iter().zip(want).all(|(a, &b)| a.to_bits() == b),
                    "{what}: row {y}"
                );
            } else {
                reader.skip_row().unwrap();
            }
        }
        assert!(
            got.iter().zip(&rows).all(|(a, &b)| a.to_bits() == b),
            "{what}: the held rows"
        );
        // Rows not announced are refused, as `read_row` refuses them.
        if h > 12 {
            let mut reader = open(&bytes);
            reader.announce_rows(Arc::new(|y| y < 6));
            let mut run = vec![0f32; 12 * row_len];
            let result = reader.read_rows(&mut run);
            let mut reader = open(&bytes);
            reader.announce_rows(Arc::new(|y| y < 6));
            let by_row = run
                .chunks_exact_mut(row_len)
                .try_for_each(|r| reader.read_row(r));
            assert_eq!(result.is_err(), by_row.is_err(), "{what}");
        }
    }
}
