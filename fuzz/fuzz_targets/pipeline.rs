//! The whole file-to-file run (`hdrtm_pipeline::run`, what `hdrtm IN -o OUT` does) on
//! arbitrary bytes with small limits. The first byte picks the operator, the output format,
//! streaming, alpha and supersampling; the rest is the input file (its format detected from
//! its first bytes, as for any input). Must never panic, and a float output must hold linear
//! display values in [0, 1] at the output size.
#![no_main]

#[path = "common.rs"]
mod common;

use hdrtm_core::operators::Operator;
use hdrtm_pipeline::Job;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, bytes)) = data.split_first() else {
        return;
    };
    let dir = std::env::temp_dir();
    let pid = std::process::id();
    let input = dir.join(format!("hdrtm-fuzz-pipeline-{pid}.in"));
    let ext = ["png", "pfm", "exr", "hdr", "jpg"][usize::from(sel >> 3) % 5];
    let output = dir.join(format!("hdrtm-fuzz-pipeline-{pid}.{ext}"));
    if std::fs::write(&input, bytes).is_err() {
        return;
    }
    let operator = Operator::ALL[usize::from(sel) % Operator::ALL.len()];
    let mut job = Job::new(&input, Some(output.clone()));
    job.open.limits = common::limits();
    // The other operators' filters are slower per pixel: keep an input fast.
    job.open.limits.max_pixels = 1 << 16;
    job.operator = operator;
    job.stream = Some(sel & 0x40 != 0);
    job.keep_alpha = sel & 0x80 != 0;
    if operator == Operator::Barladian2005 && sel & 0x20 != 0 {
        job.supersample = 2;
    }
    let n = job.supersample;
    if let Ok(report) = hdrtm_pipeline::run(job) {
        if ext == "pfm" {
            let (info, pixels) = hdrtm_io::read_image(&output, &Default::default())
                .expect("the pipeline's output reads back");
            assert_eq!(
                (info.width, info.height),
                (report.info.width / n, report.info.height / n)
            );
            for &v in &pixels {
                assert!((0.0..=1.0).contains(&v), "output {v} out of [0, 1]");
            }
        }
    }
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_file(&output);
});
