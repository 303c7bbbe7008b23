//! Criterion micro-benchmarks of the io crate on the synthetic scene at the paper's
//! 3600 × 2060: RGBE decode from memory (`rgbe::decode_bytes`), OpenEXR decode from memory
//! (`exr::decode_bytes`, f32 ZIP as `ExrWriter` writes it) and 8-bit PNG encode through
//! `create_writer` to a temporary file (default fast compression).
//!
//! `piz_3600x2060` compares the PIZ decompressors alone, the `exr` crate's and
//! `hdrtm_io::exr::piz`, on every chunk of the scene stored as half PIZ by the crate
//! (scanlines, and 64 × 64 tiles), one thread; `b44_3600x2060` the B44 ones
//! (`hdrtm_io::exr::b44`) on the same scene stored as half B44, and `dwaa_3600x2060` the DWA
//! ones (`hdrtm_io::exr::dwa`) on it stored as half DWAA (the crate's default level).
//!
//! `cargo bench -p hdrtm-io --bench codecs`. Throughput is in pixels.

#[path = "../../core/examples/scene.rs"]
#[allow(dead_code)]
mod scene;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use hdrtm_io::{create_writer, Limits, OpenOptions, OutputOptions, Row, RowWriter};
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

const WIDTH: usize = 3600;
const HEIGHT: usize = 2060;

fn write_scene(mut w: Box<dyn RowWriter>) {
    let mut row = vec![0f32; WIDTH * 3];
    for y in 0..HEIGHT {
        scene::fill_row(&mut row, y, WIDTH, HEIGHT);
        w.write_row(Row::F32(&row)).unwrap();
    }
    w.finish().unwrap();
}

fn encoded(dir: &Path, name: &str) -> Vec<u8> {
    let path = dir.join(name);
    write_scene(create_writer(&path, WIDTH, HEIGHT, 3, &OutputOptions::default()).unwrap());
    std::fs::read(&path).unwrap()
}

fn bench_decode(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let rgbe = encoded(dir.path(), "scene.hdr");
    let exr = encoded(dir.path(), "scene.exr");
    let mut g = c.benchmark_group("decode_3600x2060");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10)
        .throughput(Throughput::Elements((WIDTH * HEIGHT) as u64));
    let limits = Limits::default();
    g.bench_function("rgbe_rle", |b| {
        b.iter(|| hdrtm_io::rgbe::decode_bytes(black_box(&rgbe), &limits).unwrap())
    });
    let options = OpenOptions::default();
    g.bench_function("exr_f32_zip", |b| {
        b.iter(|| hdrtm_io::exr::decode_bytes(black_box(&exr), &options).unwrap())
    });
    g.finish();
}

fn bench_png(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.png");
    // An 8-bit image with the scene's structure: the encoder's speed depends on content.
    let mut row = vec![0f32; WIDTH * 3];
    let mut image = vec![0u8; WIDTH * HEIGHT * 3];
    for (y, dst) in image.chunks_exact_mut(WIDTH * 3).enumerate() {
        scene::fill_row(&mut row, y, WIDTH, HEIGHT);
        for (d, s) in dst.iter_mut().zip(&row) {
            *d = ((s / (1.0 + s)).sqrt() * 255.0) as u8;
        }
    }
    let mut g = c.benchmark_group("png_encode_3600x2060");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10)
        .throughput(Throughput::Elements((WIDTH * HEIGHT) as u64));
    g.bench_function("u8_fast", |b| {
        b.iter(|| {
            let mut w = create_writer(&path, WIDTH, HEIGHT, 3, &OutputOptions::default()).unwrap();
            for r in image.chunks_exact(WIDTH * 3) {
                w.write_row(Row::U8(r)).unwrap();
            }
            w.finish().unwrap();
        })
    });
    g.finish();
}

/// The scene as half RGB (`compression`, `blocks`), written by the `exr` crate, with 2 %
/// multiplicative grain as a photograph has (without it PIZ's Huffman stage has little to do);
/// its header and the bounds and bytes of its compressed chunks.
type CodecChunks = (
    exr::meta::header::Header,
    Vec<(exr::meta::attribute::IntegerBounds, Vec<u8>)>,
);

fn codec_chunks(
    compression: exr::compression::Compression,
    blocks: exr::image::Blocks,
) -> CodecChunks {
    use exr::prelude::*;
    let mut rgb = [(); 3].map(|_| Vec::with_capacity(WIDTH * HEIGHT));
    let mut row = vec![0f32; WIDTH * 3];
    let mut x = 0x1234_5678u32;
    for y in 0..HEIGHT {
        scene::fill_row(&mut row, y, WIDTH, HEIGHT);
        for (i, &v) in row.iter().enumerate() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let grain = 1.0 + 0.02 * (f32::from(x as u16) / 32768.0 - 1.0);
            rgb[i % 3].push(f16::from_f32(v * grain));
        }
    }
    let [r, g, b] = rgb;
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![
        AnyChannel::new("R", FlatSamples::F16(r)),
        AnyChannel::new("G", FlatSamples::F16(g)),
        AnyChannel::new("B", FlatSamples::F16(b)),
    ]));
    let layer = Layer::new(
        Vec2(WIDTH, HEIGHT),
        LayerAttributes::named("scene"),
        Encoding {
            compression,
            blocks,
            line_order: LineOrder::Increasing,
        },
        channels,
    );
    let mut file = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut file)
        .unwrap();
    file.set_position(0);
    let reader = exr::block::read(file, false).unwrap();
    let header = reader.meta_data().headers[0].clone();
    let expected = |b: IntegerBounds| b.size.area() * header.channels.bytes_per_pixel;
    let chunks = reader
        .all_chunks(false)
        .unwrap()
        .map(|c| {
            let c = c.unwrap();
            let indices = header.get_block_data_indices(&c.compressed_block).unwrap();
            let bounds = header
                .get_absolute_block_pixel_coordinates(indices)
                .unwrap();
            let bytes = match c.compressed_block {
                exr::block::chunk::CompressedBlock::ScanLine(b) => b.compressed_pixels_le,
                exr::block::chunk::CompressedBlock::Tile(b) => b.compressed_pixels_le,
                _ => unreachable!("flat image"),
            };
            (bounds, bytes)
        })
        .filter(|(b, bytes)| bytes.len() != expected(*b))
        .collect();
    (header, chunks)
}

type Decompress = fn(
    &exr::meta::header::Header,
    &[u8],
    exr::meta::attribute::IntegerBounds,
) -> exr::error::Result<Vec<u8>>;

fn bench_piz(c: &mut Criterion) {
    use exr::compression::Compression;
    let codecs: [(&str, Compression, Decompress); 3] = [
        ("piz", Compression::PIZ, hdrtm_io::exr::piz::decompress),
        ("b44", Compression::B44, hdrtm_io::exr::b44::decompress),
        (
            "dwaa",
            Compression::DWAA(None),
            hdrtm_io::exr::dwa::decompress,
        ),
    ];
    for (codec, compression, ours) in codecs {
        let mut g = c.benchmark_group(format!("{codec}_3600x2060"));
        g.warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(4))
            .sample_size(10)
            .throughput(Throughput::Elements((WIDTH * HEIGHT) as u64));
        for (name, blocks) in [
            ("scanlines", exr::image::Blocks::ScanLines),
            (
                "tiles64",
                exr::image::Blocks::Tiles(exr::math::Vec2(64, 64)),
            ),
        ] {
            let (header, chunks) = codec_chunks(compression, blocks);
            g.bench_function(format!("exr_crate_{name}"), |b| {
                b.iter(|| {
                    for (bounds, bytes) in &chunks {
                        black_box(
                            header
                                .compression
                                .decompress_image_section_from_le(
                                    &header,
                                    bytes.clone(),
                                    *bounds,
                                    false,
                                )
                                .unwrap(),
                        );
                    }
                })
            });
            g.bench_function(format!("hdrtm_{codec}_{name}"), |b| {
                b.iter(|| {
                    for (bounds, bytes) in &chunks {
                        black_box(ours(&header, bytes, *bounds).unwrap());
                    }
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench_decode, bench_png, bench_piz);
criterion_main!(benches);
