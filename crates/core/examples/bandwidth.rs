//! The memory-bandwidth baseline next to the kernel, on the same buffers: how close
//! `Mapper::map_image` gets to a pass that only reads every input float and writes one byte
//! per sample.
//!
//! Two baselines: `(v · 255) as u8` as asked for in issue #9 (a saturating float-to-int
//! cast per sample, which measured compute-bound here: it scales with threads), and `bits >> 23`
//! (the float's exponent byte: integer shifts and packs only), the memory system alone.
//!
//! ```text
//! cargo run --release -p hdrtm-core --example bandwidth -- [WIDTH HEIGHT RUNS]
//! ```
//!
//! `HDRTM_NO_AVX512=1` times the AVX2 kernel where the CPU has AVX-512 (the same bytes).
//!
//! Defaults: 3600 × 2060 (the paper's size), median of 11 runs after one warm-up. The input
//! is the synthetic scene of `scene.rs` (W × H × 3 `f32`), the output W × H × 3 `u8`. Both
//! passes split the image by rows with rayon, once in a one-thread pool and once in the
//! global pool (all threads, or `RAYON_NUM_THREADS`). GB/s counts the bytes read plus the
//! bytes written (15 per pixel). Prints a markdown table.

#[path = "scene.rs"]
#[allow(dead_code)]
mod scene;

use hdrtm_core::{estimate, ImageView, Mapper, OutputBuf, Params};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;

/// Median wall time of `runs` calls of `f`, in seconds, after one untimed call.
fn median_secs(runs: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// The baseline: every input float read once, one output byte written per sample, no tone
/// mapping. `as u8` saturates, so this is a clamp and a convert: cheaper than any curve.
fn plain_pass(src: &[f32], dst: &mut [u8], width: usize) {
    dst.par_chunks_mut(width * 3)
        .zip(src.par_chunks(width * 3))
        .for_each(|(d, s)| {
            for (o, &v) in d.iter_mut().zip(s) {
                *o = (v * 255.0) as u8;
            }
        });
}

/// The pure memory baseline: the top byte of each float's bits, which compiles to shifts and
/// packs (no float conversion), so what it measures is the memory system.
fn bits_pass(src: &[f32], dst: &mut [u8], width: usize) {
    dst.par_chunks_mut(width * 3)
        .zip(src.par_chunks(width * 3))
        .for_each(|(d, s)| {
            for (o, &v) in d.iter_mut().zip(s) {
                *o = (v.to_bits() >> 23) as u8;
            }
        });
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("usage: bandwidth [WIDTH HEIGHT RUNS]"))
        .collect();
    let (width, height, runs) = match args[..] {
        [] => (3600, 2060, 11),
        [w, h] => (w, h, 11),
        [w, h, r] => (w, h, r.max(1)),
        _ => panic!("usage: bandwidth [WIDTH HEIGHT RUNS]"),
    };
    let src = scene::image(width, height);
    let mut dst = vec![0u8; width * height * 3];
    let params = Params::default();
    let view = ImageView::new(&src, width, height, 3).expect("view");
    let est = estimate(&view, &params, None).expect("estimate");
    let mapper = Mapper::new(&est, &params).expect("mapper");

    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("one-thread pool");
    let all = rayon::current_num_threads();
    let pixels = (width * height) as f64;
    let bytes = pixels * 15.0;

    let mut rows = Vec::new();
    for (threads, pool) in [(1, Some(&one)), (all, None)] {
        let run = |f: &mut (dyn FnMut() + Send)| match pool {
            Some(p) => p.install(|| median_secs(runs, f)),
            None => median_secs(runs, f),
        };
        let bits = run(&mut || {
            bits_pass(black_box(&src), &mut dst, width);
            black_box(&dst);
        });
        let base = run(&mut || {
            plain_pass(black_box(&src), &mut dst, width);
            black_box(&dst);
        });
        let kernel = run(&mut || {
            mapper
                .map_image(black_box(&view), OutputBuf::U8(&mut dst), 3)
                .expect("map_image");
            black_box(&dst);
        });
        rows.push((threads, bits, base, kernel));
    }

    println!(
        "Bandwidth baseline vs kernel, {width}×{height} RGB f32 → u8 ({:.1} MB in, {:.1} MB out), median of {runs}:\n",
        pixels * 12.0 / 1e6,
        pixels * 3.0 / 1e6
    );
    println!("| pass | threads | median ms | GB/s | Mpx/s | ÷ baseline | ÷ memory only |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for (threads, bits, base, kernel) in rows {
        for (name, t) in [
            ("memory only (bits >> 23 as u8)", bits),
            ("baseline ((v·255) as u8)", base),
            ("Mapper::map_image → U8", kernel),
        ] {
            println!(
                "| {name} | {threads} | {:.2} | {:.2} | {:.0} | {:.2} | {:.2} |",
                t * 1e3,
                bytes / t / 1e9,
                pixels / t / 1e6,
                t / base,
                t / bits
            );
        }
    }
}
