//! `hdrtm sequence`: temporal filtering against flicker, following real changes, resuming.

mod common;
use common::*;
use std::path::Path;

const W: usize = 64;
const H: usize = 64;

/// A scene at `scale`, with a 6×6 light of 10⁴ units over rows/columns 3..9 when `light`.
fn frame(scale: f32, light: bool) -> Vec<f32> {
    let mut v = Vec::with_capacity(W * H * 3);
    for y in 0..H {
        for x in 0..W {
            let base = 0.05 + 2.0 * (x as f32 / W as f32) * (1.0 + 0.5 * (y as f32 / 9.0).sin());
            let l = if light && (3..9).contains(&x) && (3..9).contains(&y) {
                1e4
            } else {
                base * scale
            };
            v.extend_from_slice(&[l * 1.1, l, l * 0.8]);
        }
    }
    v
}

fn write_frames(dir: &Path, frames: &[Vec<f32>]) {
    for (i, f) in frames.iter().enumerate() {
        write_pfm(&dir.join(format!("f_{i:03}.pfm")), W, H, f);
    }
}

/// Mean 8-bit green level of each output frame outside the light's corner (rows and
/// columns ≥ 12).
fn region_means(dir: &Path, n: usize, prefix: &str) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let (_, _, _, _, px) = read_png(&dir.join(format!("{prefix}{i:03}.png")));
            let mut sum = 0.0;
            let mut count = 0.0;
            for y in 12..H {
                for x in 12..W {
                    sum += f64::from(px[(y * W + x) * 3 + 1]);
                    count += 1.0;
                }
            }
            sum / count
        })
        .collect()
}

fn mean_abs_step(v: &[f64]) -> f64 {
    v.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (v.len() - 1) as f64
}

fn run_seq(dir: &Path, out_prefix: &str, extra: &[&str]) {
    let input = format!("{}/f_%03d.pfm", dir.display());
    let output = format!("{}/{out_prefix}%03d.png", dir.display());
    let mut args = vec!["sequence", input.as_str(), "-o", output.as_str()];
    args.extend_from_slice(extra);
    let o = hdrtm(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

#[test]
fn a_blinking_light_does_not_make_the_scene_flicker() {
    // The measure: the mean absolute change, from one frame to the next, of the mean output
    // level of the region the light never touches. Without the filter the light's blinking
    // moves Lwa and Lwhite0 every frame and the whole region pumps; with it the region must be
    // at least 10 times steadier.
    let dir = tempfile::tempdir().unwrap();
    let n = 40;
    let frames: Vec<Vec<f32>> = (0..n).map(|i| frame(1.0, i % 2 == 1)).collect();
    write_frames(dir.path(), &frames);
    run_seq(dir.path(), "raw_", &["--no-temporal"]);
    run_seq(dir.path(), "flt_", &[]);
    let raw = mean_abs_step(&region_means(dir.path(), n, "raw_"));
    let flt = mean_abs_step(&region_means(dir.path(), n, "flt_"));
    eprintln!("region level change per frame: unfiltered {raw:.3}, filtered {flt:.3}");
    assert!(
        raw > 3.0,
        "the blink must matter without the filter: {raw:.2} levels per frame"
    );
    assert!(
        flt * 10.0 < raw,
        "filtered {flt:.3} vs unfiltered {raw:.3} levels per frame"
    );
}

#[test]
fn a_sunrise_is_followed() {
    // The scene brightens 1000-fold over 60 frames (2.5 s at 24 fps), steadily in log terms.
    let dir = tempfile::tempdir().unwrap();
    let n = 60;
    let frames: Vec<Vec<f32>> = (0..n)
        .map(|i| frame(1000f32.powf(i as f32 / (n - 1) as f32), false))
        .collect();
    write_frames(dir.path(), &frames);
    let est = dir.path().join("est.json");
    // Each frame with its own estimate: what the zero-lag filter must give on a steady trend.
    run_seq(dir.path(), "n_", &["--no-temporal"]);
    let own_means = region_means(dir.path(), n, "n_");
    for (filter, prefix) in [("zero-lag", "z_"), ("causal", "c_")] {
        run_seq(
            dir.path(),
            prefix,
            &["--filter", filter, "--params-out", est.to_str().unwrap()],
        );
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&est).unwrap()).unwrap();
        let rows = j.as_array().unwrap();
        assert_eq!(rows.len(), n);
        let la = |r: &serde_json::Value, k: &str| r[k]["adaptation"].as_f64().unwrap().ln();
        let own: Vec<f64> = rows.iter().map(|r| la(r, "estimate")).collect();
        let flt: Vec<f64> = rows.iter().map(|r| la(r, "filtered")).collect();
        let range = own[n - 1] - own[0];
        assert!(range > 6.0, "ln Lwa rises by {range}");
        // The filtered adaptation rises monotonically ...
        assert!(
            flt.windows(2).all(|w| w[1] >= w[0] - 1e-12),
            "{filter}: {flt:?}"
        );
        if filter == "zero-lag" {
            // ... without delay at every frame, the first and last included (2 % of the
            // range; the filter without end padding missed by 20 %) ...
            for i in 0..n {
                assert!(
                    (flt[i] - own[i]).abs() < 0.02 * range,
                    "{filter} frame {i}: {} vs {}",
                    flt[i],
                    own[i]
                );
            }
        } else {
            // ... or behind by about (1 − α)/α frames of the slope for the causal filter.
            let lag = (flt[45] - own[45]).abs() / (range / (n - 1) as f64);
            assert!((5.0..20.0).contains(&lag), "causal lag {lag} frames");
        }
        // On screen: the zero-lag frames look as each frame alone does, the first and last
        // included (a lagging end was 10 levels off); the causal filter, adapted to the
        // darker past, shows the late frames brighter.
        let means = region_means(dir.path(), n, prefix);
        if filter == "zero-lag" {
            for i in 0..n {
                assert!(
                    (means[i] - own_means[i]).abs() < 0.5,
                    "frame {i}: {} vs {}",
                    means[i],
                    own_means[i]
                );
            }
        } else {
            assert!(
                means[n - 1] > own_means[n - 1] + 5.0,
                "causal: {} vs {}",
                means[n - 1],
                own_means[n - 1]
            );
        }
    }
}

#[test]
fn one_frame_equals_the_single_image_command() {
    let dir = tempfile::tempdir().unwrap();
    write_frames(dir.path(), &[frame(3.0, true)]);
    run_seq(dir.path(), "s_", &[]);
    let single = dir.path().join("single.png");
    let o = hdrtm_os([
        dir.path().join("f_000.pfm").as_os_str(),
        "-o".as_ref(),
        single.as_os_str(),
    ]);
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(dir.path().join("s_000.png")).unwrap(),
        std::fs::read(&single).unwrap()
    );
}

#[test]
fn resumes_skips_done_frames_and_reports_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..5).map(|i| frame(1.0 + i as f32, false)).collect();
    write_frames(dir.path(), &frames);
    std::fs::write(dir.path().join("f_002.pfm"), b"PF\n64 64\n-1.0\n\x00\x00").unwrap();
    let input = format!("{}/f_%03d.pfm", dir.path().display());
    let output = format!("{}/o_%03d.png", dir.path().display());
    let o = hdrtm(&["sequence", &input, "-o", &output]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("f_002.pfm") && stderr(&o).contains("1 of 5 frames failed"),
        "{}",
        stderr(&o)
    );
    for i in [0, 1, 3, 4] {
        assert!(dir.path().join(format!("o_{i:03}.png")).is_file());
    }
    assert!(!dir.path().join("o_002.png").exists());
    // A second run leaves finished frames alone; --force rewrites them.
    std::fs::write(dir.path().join("o_000.png"), b"marker").unwrap();
    write_pfm(&dir.path().join("f_002.pfm"), W, H, &frames[2]);
    let o = hdrtm(&["sequence", &input, "-o", &output]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("4 frames already written"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(dir.path().join("o_000.png")).unwrap(),
        b"marker"
    );
    assert!(dir.path().join("o_002.png").is_file());
    let o = hdrtm(&["sequence", &input, "-o", &output, "--force"]);
    assert!(o.status.success());
    assert_ne!(
        std::fs::read(dir.path().join("o_000.png")).unwrap(),
        b"marker"
    );
}

#[test]
fn csv_params_and_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    write_frames(dir.path(), &[frame(1.0, false), frame(2.0, false)]);
    let input = format!("{}/f_*.pfm", dir.path().display());
    let output = format!("{}/{{stem}}.png", dir.path().display());
    let csv = dir.path().join("p.csv");
    let o = hdrtm(&[
        "sequence",
        &input,
        "-o",
        &output,
        "--params-out",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("index,number,input,output,adaptation,adaptation_filtered"));
    assert_eq!(text.lines().count(), 3);
    for bad in [
        vec!["sequence", &input, "-o", "one.png"],
        vec!["sequence", "nothing_%04d.exr", "-o", "x_%04d.png"],
        vec!["sequence", &input, "-o", &output, "--fps", "0"],
    ] {
        let o = hdrtm(&bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
}

#[test]
fn plot_draws_both_series_before_and_after_filtering() {
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..12).map(|i| frame(1.0, i % 2 == 1)).collect();
    write_frames(dir.path(), &frames);
    let plot = dir.path().join("est.png");
    run_seq(dir.path(), "p_", &["--plot", plot.to_str().unwrap()]);
    let (w, h, ch, _, px) = read_png(&plot);
    assert_eq!((w, h, ch), (960, 480, 3));
    // The adaptation series is drawn in blue, the white in red, both fully saturated where
    // the thick (filtered) lines run.
    let blue = px
        .chunks(3)
        .filter(|p| p[2] > 150 && p[0] < 60 && p[1] < 140)
        .count();
    let red = px
        .chunks(3)
        .filter(|p| p[0] > 190 && p[1] < 60 && p[2] < 60)
        .count();
    assert!(blue > 500 && red > 500, "blue {blue}, red {red} pixels");
}

/// `hdrtm ARGS`, killed if it has not ended within a minute (a hang fails the test instead of
/// stalling the suite).
fn hdrtm_within_a_minute(args: &[&str]) -> std::process::ExitStatus {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("run hdrtm");
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait for hdrtm") {
            return status;
        }
        if start.elapsed() > std::time::Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?}: no end within a minute");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn frames_mapped_in_memory_on_one_pool_thread_end_and_match_the_streamed_ones() {
    // Frames wide enough for several blocks of rows (42 rows of 2048 pixels each): a sequence
    // maps its frames on the pool, where pass 2 maps a picture in memory block by block on
    // the frame's own thread (elsewhere, as pool jobs); with one thread nothing may wait on a
    // job that only this thread could run.
    let (w, h) = (2048, 300);
    let dir = tempfile::tempdir().unwrap();
    for i in 0..3 {
        let v: Vec<f32> = (0..w * h)
            .flat_map(|p| {
                let (x, y) = ((p % w) as f32, (p / w) as f32);
                let l = (0.01 + x / w as f32 * 40.0) * (1.0 + 0.3 * (y * 0.05 + i as f32).sin());
                [l * 1.2, l, l * 0.7]
            })
            .collect();
        write_pfm(&dir.path().join(format!("f_{i:03}.pfm")), w, h, &v);
    }
    let input = format!("{}/f_%03d.pfm", dir.path().display());
    let mut outs = Vec::new();
    for (k, extra) in [
        ["--streaming", "always", "--threads", "2"],
        ["--streaming", "never", "--threads", "1"],
        ["--streaming", "never", "--threads", "2"],
    ]
    .iter()
    .enumerate()
    {
        let output = format!("{}/o{k}_%03d.png", dir.path().display());
        let mut args = vec!["sequence", input.as_str(), "-o", output.as_str(), "-q"];
        args.extend_from_slice(extra);
        assert!(hdrtm_within_a_minute(&args).success(), "{args:?}");
        outs.push(
            (0..3)
                .map(|i| std::fs::read(dir.path().join(format!("o{k}_{i:03}.png"))).unwrap())
                .collect::<Vec<_>>(),
        );
    }
    assert!(
        outs[0] == outs[1],
        "streamed and in memory on one thread differ"
    );
    assert!(
        outs[0] == outs[2],
        "streamed and in memory on two threads differ"
    );
}
