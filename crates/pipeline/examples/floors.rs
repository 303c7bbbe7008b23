//! How far a run is from its floor: each stage of `hdrtm FILE -o OUT.png` measured alone, on
//! the same file, the same binary and the same machine, beside the whole run (issue #15's
//! report).
//!
//! ```text
//! cargo run --release -p hdrtm-pipeline --example floors -- [--runs N] FILE...
//! ```
//!
//! For each file, the median wall time of `N` runs (default 5, after one untimed run) and the
//! mean CPU time (user + system of the process, from `/proc/self/stat`, so Linux only; "–"
//! elsewhere) of:
//!
//! - **pass 1**: what the run does before it can map (the run's own estimate: the sampled
//!   rows for a streamed input; every row, held as `f16`, for an input decoded once);
//! - **decode**: every row read through the same reader as pass 2 reads them (the chunk-
//!   parallel decoders included), into one reused row buffer; for an input decoded once,
//!   pass 2 converts the held `f16` rows instead, so its decode is that conversion;
//! - **map**: `Mapper::map_image` of the decoded image on every thread, to what the run's
//!   writer takes (8-bit sRGB; `f32` for an input mapped in the wide working space);
//! - **encode**: the PNG writer of the run (`create_writer` with the default options and
//!   the input's working space, the strip-parallel deflate) given the mapped rows, to a
//!   temporary file;
//! - **run**: the whole `hdrtm_pipeline::run`, to a temporary PNG.
//!
//! The floor is pass 1 followed by pass 2 at the slower of its slowest stage and its stages'
//! CPU shared by every core: `pass 1 + max(decode, map, encode, (their CPU) / cores)`, a
//! bound that perfect overlap would reach. Prints a Markdown table with the run ÷ the floor.
//! Numbers only, not a test: the machine's noise is in them.

use half::f16;
use half::slice::HalfFloatSliceExt;
use half::vec::HalfBitsVecExt;
use hdrtm_core::{ImageView, Mapped, Mapper, Sampler};
use hdrtm_io::{OpenOptions, OutputOptions, Row};
use hdrtm_pipeline::{input, Job};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// CPU seconds of this process so far (user + system), `None` where `/proc` has none.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command's closing parenthesis; utime and stime are the 14th and 15th
    // of the line, in clock ticks (USER_HZ, which Linux fixes at 100 for user space).
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let user: f64 = fields.get(11)?.parse().ok()?;
    let system: f64 = fields.get(12)?.parse().ok()?;
    Some((user + system) / 100.0)
}

/// One stage's median wall seconds and mean CPU seconds over `runs` runs.
#[derive(Debug, Clone, Copy)]
struct Timing {
    wall: f64,
    cpu: Option<f64>,
}

/// Times `f`: one untimed call, then `runs` timed ones.
fn time(runs: usize, mut f: impl FnMut()) -> Timing {
    f();
    let cpu0 = cpu_seconds();
    let mut walls: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = cpu0.zip(cpu_seconds()).map(|(a, b)| (b - a) / runs as f64);
    walls.sort_by(f64::total_cmp);
    Timing {
        wall: walls[walls.len() / 2],
        cpu,
    }
}

struct Measured {
    name: String,
    held: bool,
    pass1: Timing,
    decode: Timing,
    map: Timing,
    encode: Timing,
    run: Timing,
}

fn measure(path: &Path, runs: usize, dir: &Path) -> Result<Measured, String> {
    let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let out = dir.join("out.png");
    let job = Job::new(path, Some(out.clone()));
    let report = hdrtm_pipeline::run(job.clone()).map_err(|e| fail(&e))?;
    let held = report.held_half;
    let open = OpenOptions {
        wide_working: report.info.working != hdrtm_io::color::WorkingSpace::Rec709,
        ..OpenOptions::default()
    };
    let (info, image) = input::read_image(path, &open).map_err(|e| fail(&e))?;
    let (width, height, sc) = (info.width, info.height, info.channels);
    let view = ImageView::new(&image, width, height, sc).map_err(|e| fail(&e))?;
    let mut mapper = Mapper::new(&report.estimate, &report.params).map_err(|e| fail(&e))?;
    if info.working != hdrtm_io::color::WorkingSpace::Rec709 {
        mapper = mapper.unclipped();
    }

    // Pass 1 as the run does it: an estimate-only job streams the sampled rows; an input
    // decoded once reads every row, samples the grid's rows and holds every row as f16.
    let pass1 = if held {
        let half_row = info.row_len();
        time(runs, || {
            // As `hdrtm_pipeline`'s pass 1: fresh pages advised huge, the chunks decoded
            // straight into the held picture, then the sampled rows converted.
            let mut half: Vec<f16> =
                hdrtm_core::memory::zeroed_held(half_row * height).reinterpret_into();
            let mut reader = input::open(path, &open).expect("open");
            let mut sampler =
                Sampler::new(width, height, &report.params, info.luminance_scale).expect("grid");
            reader.read_rest_half(&mut half, &mut |_| {}).expect("read");
            let mut row = vec![0f32; half_row];
            for (y, src) in half.chunks_exact(half_row.max(1)).enumerate() {
                if sampler.wants_row(y) {
                    src.convert_to_f32_slice(&mut row);
                    sampler.push_row(y, &row, sc).expect("sample");
                }
            }
            black_box((&half, sampler.finish()));
        })
    } else {
        let mut estimate_job = Job::new(path, None);
        estimate_job.open = open.clone();
        time(runs, || {
            black_box(hdrtm_pipeline::run(estimate_job.clone()).expect("pass 1"));
        })
    };
    let decode = if held {
        let half: Vec<f16> = image.iter().map(|&v| f16::from_f32(v)).collect();
        let mut buf = vec![0f32; half.len()];
        time(runs, || {
            half.convert_to_f32_slice(&mut buf);
            black_box(&buf);
        })
    } else {
        time(runs, || {
            let mut reader = input::open(path, &open).expect("open");
            let mut row = vec![0f32; info.row_len()];
            for _ in 0..height {
                reader.read_row(&mut row).expect("read");
                black_box(&row);
            }
        })
    };
    // The run's writer: 8-bit sRGB from Rec. 709 rows, or `f32` rows converted from the wide
    // working space.
    let encoded = dir.join("encoded.png");
    let options = OutputOptions {
        working: info.working,
        ..OutputOptions::default()
    };
    let kind = hdrtm_io::create_writer(&encoded, width, height, 3, &options)
        .map_err(|e| fail(&e))?
        .sample_kind();
    let len = width * height * 3;
    let mut mapped = Mapped::zeroed(kind, len);
    let map = time(runs, || {
        mapper
            .map_image(&view, mapped.buf_mut(0..len), 3)
            .expect("map");
        black_box(&mapped);
    });
    let encode = time(runs, || {
        let mut writer =
            hdrtm_io::create_writer(&encoded, width, height, 3, &options).expect("writer");
        for y in 0..height {
            writer
                .write_row(Row::of(&mapped, y * width * 3..(y + 1) * width * 3))
                .expect("write");
        }
        writer.finish().expect("finish");
    });
    let run = time(runs, || {
        black_box(hdrtm_pipeline::run(job.clone()).expect("run"));
    });
    Ok(Measured {
        name: path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        ),
        held,
        pass1,
        decode,
        map,
        encode,
        run,
    })
}

fn main() {
    let mut runs = 5;
    let mut files: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--runs" {
            runs = args
                .next()
                .and_then(|n| n.parse().ok())
                .filter(|&n: &usize| n > 0)
                .expect("--runs N (at least 1)");
        } else {
            files.push(a.into());
        }
    }
    assert!(
        !files.is_empty(),
        "usage: floors [--runs N] FILE... (e.g. bench/work/photo_*)"
    );
    let cores = rayon::current_num_threads();
    let dir = tempfile::tempdir().expect("a temporary directory");
    println!(
        "Each stage alone and the whole run, file → 8-bit PNG, {cores} threads, median wall ms of {runs} (mean CPU ms in brackets):\n"
    );
    println!("| input | pass 1 | pass 2 decode | map | encode | floor | run | run ÷ floor |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let ms = |t: Timing| match t.cpu {
        Some(c) => format!("{:.0} ({:.0})", t.wall * 1e3, c * 1e3),
        None => format!("{:.0} (–)", t.wall * 1e3),
    };
    for path in &files {
        let r = match measure(path, runs, dir.path()) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("floors: {e}");
                std::process::exit(1);
            }
        };
        let stages = [r.decode, r.map, r.encode];
        let slowest = stages.iter().map(|t| t.wall).fold(0.0, f64::max);
        let shared = stages
            .iter()
            .map(|t| t.cpu)
            .sum::<Option<f64>>()
            .map_or(0.0, |c| c / cores as f64);
        let floor = r.pass1.wall + slowest.max(shared);
        println!(
            "| {}{} | {} | {} | {} | {} | {:.0} | {} | {:.2} |",
            r.name,
            if r.held { " (decoded once)" } else { "" },
            ms(r.pass1),
            ms(r.decode),
            ms(r.map),
            ms(r.encode),
            floor * 1e3,
            ms(r.run),
            r.run.wall / floor
        );
    }
}
