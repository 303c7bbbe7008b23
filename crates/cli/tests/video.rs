//! Video through ffmpeg: `hdrtm sequence FRAMES -o out.mp4`, `hdrtm sequence in.mkv -o ...`.
//! The test videos are made here with ffmpeg (small: 96×64, a dozen frames); every test skips
//! without ffmpeg (and fails with `CI` set).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

const W: usize = 96;
const H: usize = 64;

/// A smooth scene (linear RGB) times `scale`, with a 6×6 light of `light` over rows and
/// columns 3..9 when `light > 0`.
fn scene(scale: f32, light: f32) -> Vec<f32> {
    let mut v = Vec::with_capacity(W * H * 3);
    for y in 0..H {
        for x in 0..W {
            let base = 0.05 + 2.0 * (x as f32 / W as f32) * (1.0 + 0.5 * (y as f32 / 9.0).sin());
            let l = if light > 0.0 && (3..9).contains(&x) && (3..9).contains(&y) {
                light
            } else {
                base * scale
            };
            v.extend_from_slice(&[l * 1.1, l, l * 0.8]);
        }
    }
    v
}

fn write_frames(dir: &Path, frames: &[Vec<f32>]) -> String {
    for (i, f) in frames.iter().enumerate() {
        write_pfm(&dir.join(format!("f_{i:03}.pfm")), W, H, f);
    }
    format!("{}/f_%03d.pfm", dir.display())
}

fn run_ok(cmd: &mut Command) -> Vec<u8> {
    let o = cmd.output().expect("run");
    assert!(
        o.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

/// ffprobe's entries of the first video stream, and whether there is an audio stream.
fn probe(path: &Path) -> (serde_json::Value, bool) {
    let out = run_ok(
        Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-show_entries"])
            .arg("stream=codec_type,codec_name,width,height,pix_fmt,r_frame_rate,color_transfer,color_primaries,color_space,color_range,nb_read_frames")
            .args(["-of", "json"])
            .arg(path),
    );
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let streams = v["streams"].as_array().unwrap().clone();
    let audio = streams.iter().any(|s| s["codec_type"] == "audio");
    let video = streams
        .into_iter()
        .find(|s| s["codec_type"] == "video")
        .unwrap();
    (video, audio)
}

/// Every frame of an SDR video as 8-bit RGB (BT.709 limited range decoded).
fn decode_rgb24(path: &Path) -> Vec<Vec<u8>> {
    let out = run_ok(
        Command::new("ffmpeg")
            .args(["-nostdin", "-v", "error", "-i"])
            .arg(path)
            .args([
                "-vf",
                "scale=in_color_matrix=bt709:in_range=tv:flags=accurate_rnd+full_chroma_int,format=rgb24",
                "-f",
                "rawvideo",
                "pipe:1",
            ]),
    );
    assert_eq!(out.len() % (W * H * 3), 0);
    out.chunks(W * H * 3).map(<[u8]>::to_vec).collect()
}

/// An HDR10 clip (PQ, BT.2020, 10-bit HEVC, nearly lossless) of `frames` in cd/m² (BT.709
/// primaries), at `fps`; with a half-second AAC tone when `audio`.
fn make_pq_video(path: &Path, frames: &[Vec<f32>], fps: u32, audio: bool) {
    // gbrpf32le: planes G, B, R; zscale's linear 1.0 is its npl, 10000 cd/m², PQ's peak.
    // Brighter values are clipped to it, as a PQ master is: Debian's ffmpeg 5.1.9 turns
    // them into 0 (black), where earlier builds clipped them.
    let mut raw = Vec::new();
    for f in frames {
        for p in [1, 2, 0] {
            for px in f.chunks_exact(3) {
                raw.extend_from_slice(&(px[p] / 10000.0).clamp(0.0, 1.0).to_le_bytes());
            }
        }
    }
    let raw_path = path.with_extension("raw");
    std::fs::write(&raw_path, raw).unwrap();
    let mut cmd = Command::new("ffmpeg");
    cmd.args([
        "-nostdin",
        "-v",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "gbrpf32le",
    ])
    .args([
        "-s",
        &format!("{W}x{H}"),
        "-framerate",
        &fps.to_string(),
        "-i",
    ])
    .arg(&raw_path);
    if audio {
        cmd.args([
            "-f",
            "lavfi",
            "-i",
            "sine=frequency=440:duration=0.5",
            "-c:a",
            "aac",
        ]);
    }
    cmd.args([
        "-vf",
        "zscale=tin=linear:pin=709:npl=10000:t=smpte2084:p=2020:m=2020_ncl:r=limited,format=yuv420p10le",
        "-c:v",
        "libx265",
        "-x265-params",
        "log-level=error",
        "-crf",
        "4",
        "-color_trc",
        "smpte2084",
        "-color_primaries",
        "bt2020",
        "-colorspace",
        "bt2020nc",
        "-color_range",
        "tv",
    ])
    .arg(path);
    run_ok(&mut cmd);
    std::fs::remove_file(raw_path).unwrap();
}

/// A lossless (FFV1, 16-bit RGB) video of uniform frames with the code values `codes` (of
/// 65535) and the transfer `trc`.
fn make_uniform_video(path: &Path, codes: &[u16], trc: &str) {
    let mut raw = Vec::new();
    for &c in codes {
        for _ in 0..32 * 16 * 3 {
            raw.extend_from_slice(&c.to_le_bytes());
        }
    }
    let raw_path = path.with_extension("raw");
    std::fs::write(&raw_path, raw).unwrap();
    run_ok(
        Command::new("ffmpeg")
            .args([
                "-nostdin", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb48le",
            ])
            .args(["-s", "32x16", "-framerate", "10", "-i"])
            .arg(&raw_path)
            .args(["-c:v", "ffv1", "-pix_fmt", "gbrp16le", "-color_trc", trc])
            .args([
                "-color_primaries",
                "bt2020",
                "-colorspace",
                "rgb",
                "-color_range",
                "pc",
            ])
            .arg(path),
    );
    std::fs::remove_file(raw_path).unwrap();
}

/// The `adaptation` column of a `--params-out` CSV (per-frame, before filtering).
fn adaptations(csv: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "adaptation").unwrap();
    lines
        .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
        .collect()
}

/// Names in `dir` that are temporaries of an output.
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".hdrtm-tmp"))
        .collect()
}

/// A stand-in for ffmpeg: a shell script that answers `-encoders` with the real ffmpeg and
/// otherwise runs `body`.
#[cfg(unix)]
fn fake_ffmpeg(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("fake-ffmpeg.sh");
    std::fs::write(
        &p,
        format!("#!/bin/sh\ncase \"$*\" in *-encoders*) exec ffmpeg \"$@\";; esac\n{body}\n"),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

#[cfg(unix)]
fn hdrtm_env(args: &[&str], env: &[(&str, &Path)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hdrtm"));
    c.args(args).env_remove("CI");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run hdrtm")
}

/// Mean 8-bit green level outside the light's corner (rows and columns ≥ 12).
fn region_mean(px: &[u8]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0.0;
    for y in 12..H {
        for x in 12..W {
            sum += f64::from(px[(y * W + x) * 3 + 1]);
            n += 1.0;
        }
    }
    sum / n
}

fn mean_abs_step(v: &[f64]) -> f64 {
    v.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (v.len() - 1) as f64
}

#[test]
fn frames_to_h264_count_size_tags_and_the_first_frame() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..12).map(|i| scene(1.0 + 0.05 * i as f32, 0.0)).collect();
    let input = write_frames(dir.path(), &frames);
    let out = dir.path().join("out.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        input.as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
        "--no-temporal".as_ref(),
        "--fps".as_ref(),
        "30".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (s, audio) = probe(&out);
    assert_eq!(s["codec_name"], "h264");
    assert_eq!(
        (s["width"].as_u64(), s["height"].as_u64()),
        (Some(96), Some(64))
    );
    assert_eq!(s["pix_fmt"], "yuv420p");
    assert_eq!(s["r_frame_rate"], "30/1");
    assert_eq!(s["nb_read_frames"], "12");
    for k in ["color_transfer", "color_primaries", "color_space"] {
        assert_eq!(s[k], "bt709", "{k}");
    }
    assert_eq!(s["color_range"], "tv");
    assert!(!audio);
    assert!(temporaries(dir.path()).is_empty());

    // Frame 0 against the single-image command on the same file. The tolerance is the
    // codec's: 4:2:0 chroma and CRF 18 on a smooth scene.
    let reference = dir.path().join("ref.png");
    let o = hdrtm_os([
        dir.path().join("f_000.pfm").as_os_str(),
        "-o".as_ref(),
        reference.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, _, _, want) = read_png(&reference);
    let got = decode_rgb24(&out);
    assert_eq!(got.len(), 12);
    let diffs: Vec<f64> = got[0]
        .iter()
        .zip(&want)
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).abs())
        .collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let max = diffs.iter().copied().fold(0.0, f64::max);
    eprintln!("frame 0 vs the single image: mean {mean:.3}, max {max} levels");
    assert!(mean < 1.5 && max <= 12.0, "mean {mean:.3}, max {max}");
}

#[test]
fn ten_bit_codecs_and_containers() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..4).map(|_| scene(1.0, 0.0)).collect();
    let input = write_frames(dir.path(), &frames);
    for (name, codec, want, pix) in [
        ("o.mkv", Some("hevc"), "hevc", "yuv420p10le"),
        ("o.mov", Some("prores"), "prores", "yuv422p10le"),
        ("o.webm", None, "av1", "yuv420p10le"),
    ] {
        let out = dir.path().join(name);
        let mut args = vec!["sequence".to_string(), input.clone(), "-o".into()];
        args.push(out.display().to_string());
        if let Some(c) = codec {
            args.extend(["--codec".into(), c.into()]);
        }
        let o = hdrtm_os(&args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let (s, _) = probe(&out);
        assert_eq!(s["codec_name"], want, "{name}");
        assert_eq!(s["pix_fmt"], pix, "{name}");
        assert_eq!(s["nb_read_frames"], "4", "{name}");
        assert_eq!(s["color_primaries"], "bt709", "{name}");
    }
    // What cannot be written: an error naming the output, nothing written.
    for (name, extra, code, says) in [
        ("x.webm", vec!["--codec", "h264"], 1, "WebM"),
        ("x.mp4", vec!["--codec", "prores"], 1, "ProRes"),
        (
            "x.mov",
            vec!["--codec", "prores", "--crf", "10"],
            1,
            "--crf",
        ),
        ("x.png", vec!["--crf", "10"], 2, "video output"),
        ("x.png", vec!["--preset", "fast"], 2, "video output"),
        (
            "x.mov",
            vec!["--codec", "prores", "--preset", "fast"],
            1,
            "--preset",
        ),
        ("x.mp4", vec!["--preset", "quick"], 1, "veryfast"),
    ] {
        let out = dir.path().join(name);
        let mut args = vec!["sequence".to_string(), input.clone(), "-o".into()];
        args.push(out.display().to_string());
        args.extend(extra.iter().map(|s| s.to_string()));
        let o = hdrtm_os(&args);
        assert_eq!(o.status.code(), Some(code), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{name}: {}", stderr(&o));
        assert!(!out.exists());
    }
    // An odd size cannot be 4:2:0.
    let odd = dir.path().join("odd.pfm");
    write_pfm(&odd, 5, 4, &[1.0; 60]);
    let out = dir.path().join("odd.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        odd.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("odd.mp4") && stderr(&o).contains("even"),
        "{}",
        stderr(&o)
    );
    assert!(temporaries(dir.path()).is_empty());
}

#[test]
fn hdr10_video_in_keeps_size_rate_and_audio() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..12)
        .map(|i| scene(100.0 + 10.0 * i as f32, 0.0))
        .collect();
    let clip = dir.path().join("pq.mkv");
    make_pq_video(&clip, &frames, 25, true);
    let out = dir.path().join("sdr.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (s, audio) = probe(&out);
    assert_eq!(
        (s["width"].as_u64(), s["height"].as_u64()),
        (Some(96), Some(64))
    );
    assert_eq!(s["r_frame_rate"], "25/1");
    assert_eq!(s["nb_read_frames"], "12");
    assert_eq!(s["color_transfer"], "bt709");
    assert!(audio, "the audio is copied");

    let out2 = dir.path().join("mute.mkv");
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        out2.as_os_str(),
        "--no-audio".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!probe(&out2).1, "--no-audio");

    // The input is never the output.
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        clip.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("overwrite the input"), "{}", stderr(&o));

    // --fps belongs to the input.
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        out2.as_os_str(),
        "--fps".as_ref(),
        "30".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn hdr10_frame_equals_the_single_image_mapping_of_the_decoded_frame() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..6)
        .map(|i| scene(300.0 + 40.0 * i as f32, 4000.0))
        .collect();
    let clip = dir.path().join("pq.mkv");
    make_pq_video(&clip, &frames, 24, false);
    std::fs::create_dir(dir.path().join("png")).unwrap();
    let pattern = format!("{}/png/%04d.png", dir.path().display());
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        pattern.as_ref(),
        "--no-temporal".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let names: Vec<_> = std::fs::read_dir(dir.path().join("png")).unwrap().collect();
    assert_eq!(names.len(), 6);
    // The same frame decoded by ffmpeg alone, in cd/m² (zscale npl=1), as one image with
    // k = 1: the two decodes are the same floats up to the scale's rounding.
    let planes = run_ok(
        Command::new("ffmpeg")
            .args(["-nostdin", "-v", "error", "-i"])
            .arg(&clip)
            .args([
                "-frames:v",
                "1",
                "-vf",
                "zscale=t=linear:npl=1:p=bt709,format=gbrpf32le",
                "-f",
                "rawvideo",
                "pipe:1",
            ]),
    );
    assert_eq!(planes.len(), W * H * 12);
    let plane = |p: usize, i: usize| {
        let o = (p * W * H + i) * 4;
        f32::from_le_bytes(planes[o..o + 4].try_into().unwrap())
    };
    let rgb: Vec<f32> = (0..W * H)
        .flat_map(|i| [plane(2, i), plane(0, i), plane(1, i)])
        .collect();
    let pfm = dir.path().join("frame0.pfm");
    write_pfm(&pfm, W, H, &rgb);
    let reference = dir.path().join("ref.png");
    let o = hdrtm_os([
        pfm.as_os_str(),
        "-o".as_ref(),
        reference.as_os_str(),
        "--luminance-scale".as_ref(),
        "1".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, _, _, want) = read_png(&reference);
    let (w, h, _, _, got) = read_png(&dir.path().join("png/0000.png"));
    assert_eq!((w, h), (W, H));
    let max = got
        .iter()
        .zip(&want)
        .map(|(&a, &b)| a.abs_diff(b))
        .max()
        .unwrap();
    assert!(
        max <= 1,
        "frame 0 differs by {max} levels from the single image"
    );
}

#[test]
fn pq_is_absolute_and_hlg_scales_to_its_peak() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // PQ code 1.0 is 10000 cd/m²; code 32768/65535 is 92.2528 cd/m² by ST 2084's EOTF
    // (m1 = 0.1593, m2 = 78.84, c1 = 0.8359, c2 = 18.85, c3 = 18.69); k is 1, so a uniform
    // frame's Lwa is its luminance.
    let pq = dir.path().join("pq.mkv");
    make_uniform_video(&pq, &[65535, 32768], "smpte2084");
    let csv = dir.path().join("pq.csv");
    let out = dir.path().join("pq.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        pq.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--params-out".as_ref(),
        csv.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = adaptations(&csv);
    assert!((a[0] / 10000.0 - 1.0).abs() < 1e-4, "{a:?}");
    assert!((a[1] / 92.2528 - 1.0).abs() < 5e-4, "{a:?}");

    // HLG code 1.0 is the nominal peak.
    let hlg = dir.path().join("hlg.mkv");
    make_uniform_video(&hlg, &[65535, 65535], "arib-std-b67");
    for (peak, want) in [(None, 1000.0), (Some("400"), 400.0)] {
        let mut args = vec![
            "sequence".to_string(),
            hlg.display().to_string(),
            "-o".into(),
            out.display().to_string(),
            "--params-out".into(),
            csv.display().to_string(),
        ];
        if let Some(p) = peak {
            args.extend(["--hlg-peak".into(), p.into()]);
        }
        let o = hdrtm_os(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let a = adaptations(&csv);
        assert!((a[0] / want - 1.0).abs() < 1e-3, "{peak:?}: {a:?}");
    }
}

#[test]
fn a_blinking_light_does_not_flicker_in_video_out_or_in() {
    if !ffmpeg_present() {
        return;
    }
    // The measure of tests/sequence.rs: the mean change per frame of the mean level of the
    // region the light never touches; with the filter at least 10 times steadier. H.264 at
    // CRF 0 and a near-lossless source keep the codec's noise below the bound.
    let dir = tempfile::tempdir().unwrap();
    let n = 24;
    let frames: Vec<Vec<f32>> = (0..n)
        .map(|i| scene(1.0, if i % 2 == 1 { 1e4 } else { 0.0 }))
        .collect();
    let input = write_frames(dir.path(), &frames);
    let steps = |out: &Path| {
        mean_abs_step(
            &decode_rgb24(out)
                .iter()
                .map(|f| region_mean(f))
                .collect::<Vec<_>>(),
        )
    };
    let run = |name: &str, input: &str, extra: &[&str]| -> PathBuf {
        let out = dir.path().join(name);
        let mut args = vec!["sequence", input, "-o", out.to_str().unwrap(), "--crf", "0"];
        args.extend_from_slice(extra);
        let o = hdrtm(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        out
    };
    let raw = steps(&run("raw.mp4", &input, &["--no-temporal"]));
    let flt = steps(&run("flt.mp4", &input, &[]));
    eprintln!("frames → video: unfiltered {raw:.3}, filtered {flt:.3} levels per frame");
    assert!(raw > 3.0 && flt * 10.0 < raw, "{raw:.3} vs {flt:.3}");

    let hdr: Vec<Vec<f32>> = frames
        .iter()
        .map(|f| f.iter().map(|v| v * 179.0).collect())
        .collect();
    let clip = dir.path().join("blink.mkv");
    make_pq_video(&clip, &hdr, 24, false);
    let clip = clip.display().to_string();
    let raw = steps(&run("vraw.mp4", &clip, &["--no-temporal"]));
    let flt = steps(&run("vflt.mp4", &clip, &[]));
    eprintln!("video → video: unfiltered {raw:.3}, filtered {flt:.3} levels per frame");
    assert!(raw > 3.0 && flt * 10.0 < raw, "{raw:.3} vs {flt:.3}");
}

#[test]
fn sdr_garbage_and_truncated_inputs_are_refused() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..12)
        .map(|i| scene(100.0 + 10.0 * i as f32, 0.0))
        .collect();
    let clip = dir.path().join("pq.mkv");
    make_pq_video(&clip, &frames, 24, false);
    let sdr = dir.path().join("sdr.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        sdr.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let garbage = dir.path().join("garbage.mkv");
    std::fs::write(
        &garbage,
        (0..5000u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let bytes = std::fs::read(&clip).unwrap();
    let truncated = dir.path().join("truncated.mkv");
    std::fs::write(&truncated, &bytes[..bytes.len() * 4 / 5]).unwrap();

    for (input, says) in [
        (&sdr, "SDR"),
        (&garbage, "not a video"),
        (&truncated, "truncated"),
    ] {
        for out in ["out.mp4", "png_%04d.png"] {
            let out = dir.path().join(out);
            let o = hdrtm_os([
                "sequence".as_ref(),
                input.as_os_str(),
                "-o".as_ref(),
                out.as_os_str(),
            ]);
            let e = stderr(&o);
            assert_eq!(o.status.code(), Some(1), "{}: {e}", input.display());
            assert!(
                e.contains(&*input.file_name().unwrap().to_string_lossy()) && e.contains(says),
                "{e}"
            );
        }
        assert!(!dir.path().join("out.mp4").exists());
        assert!(!dir.path().join("png_0000.png").exists());
    }
    assert!(temporaries(dir.path()).is_empty());
}

#[test]
#[cfg(unix)] // shell scripts stand in for ffmpeg
fn a_missing_ffmpeg_or_encoder_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_frames(dir.path(), &[scene(1.0, 0.0), scene(1.0, 0.0)]);
    let out = dir.path().join("out.mp4");
    let missing = dir.path().join("no-such-ffmpeg");
    let o = hdrtm_env(
        &["sequence", &input, "-o", out.to_str().unwrap()],
        &[("HDRTM_FFMPEG", &missing)],
    );
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("no-such-ffmpeg not found") && e.contains("out.mp4"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(!out.exists() && temporaries(dir.path()).is_empty());

    // An ffmpeg without the encoder.
    let bare = dir.path().join("bare.sh");
    std::fs::write(&bare, "#!/bin/sh\necho ' V..... rawvideo  raw video'\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&bare, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = hdrtm_env(
        &[
            "sequence",
            &input,
            "-o",
            out.to_str().unwrap(),
            "--codec",
            "hevc",
        ],
        &[("HDRTM_FFMPEG", &bare)],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("no hevc encoder (libx265)"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists() && temporaries(dir.path()).is_empty());
}

#[test]
#[cfg(unix)] // shell scripts stand in for ffmpeg
fn ffmpeg_killed_mid_run_leaves_nothing() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..20).map(|i| scene(1.0 + 0.01 * i as f32, 0.0)).collect();
    let input = write_frames(dir.path(), &frames);
    // The encoder reads two frames' worth, then is killed.
    let fake = fake_ffmpeg(dir.path(), "head -c 40000 >/dev/null\nkill -9 $$");
    let out = dir.path().join("out.mp4");
    let o = hdrtm_env(
        &["sequence", &input, "-o", out.to_str().unwrap()],
        &[("HDRTM_FFMPEG", &fake)],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("out.mp4") && e.contains("signal 9"), "{e}");
    assert!(!out.exists() && temporaries(dir.path()).is_empty());

    // The decoder dies after 100 kB of frames.
    let clip = dir.path().join("pq.mkv");
    let hdr: Vec<Vec<f32>> = frames
        .iter()
        .map(|f| f.iter().map(|v| v * 179.0).collect())
        .collect();
    make_pq_video(&clip, &hdr, 24, false);
    let fake = fake_ffmpeg(dir.path(), "ffmpeg \"$@\" | head -c 100000\nkill -9 $$");
    let o = hdrtm_env(
        &[
            "sequence",
            clip.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        &[("HDRTM_FFMPEG", &fake)],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("pq.mkv"), "{}", stderr(&o));
    assert!(!out.exists() && temporaries(dir.path()).is_empty());
}

#[test]
#[cfg(unix)] // shell scripts stand in for ffmpeg
fn sigterm_kills_and_waits_ffmpeg() {
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Vec<f32>> = (0..20).map(|_| scene(1.0, 0.0)).collect();
    let input = write_frames(dir.path(), &frames);
    let pidfile = dir.path().join("ffmpeg.pid");
    // An "encoder" that never reads: hdrtm blocks on the full pipe.
    let fake = fake_ffmpeg(dir.path(), "echo $$ > \"$PIDFILE\"\nexec sleep 60");
    let out = dir.path().join("out.mp4");
    let mut child = Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(["sequence", &input, "-o", out.to_str().unwrap()])
        .env("HDRTM_FFMPEG", &fake)
        .env("PIDFILE", &pidfile)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let pid = loop {
        if let Some(p) = std::fs::read_to_string(&pidfile)
            .ok()
            .and_then(|s| s.trim().parse::<u32>().ok())
        {
            break p;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "ffmpeg never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(300));
    let alive = |pid: u32| {
        Command::new("kill")
            .args(["-0", &pid.to_string()])
            .stderr(Stdio::null())
            .status()
            .unwrap()
            .success()
    };
    assert!(alive(pid));
    run_ok(Command::new("kill").args(["-TERM", &child.id().to_string()]));
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143));
    assert!(!alive(pid), "ffmpeg ({pid}) outlived hdrtm");
    assert!(!out.exists() && temporaries(dir.path()).is_empty());
}

/// A `--params-out` CSV without its `output` column (the file names differ between runs).
fn estimates_without_outputs(csv: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(csv).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "output").unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(col);
            f.join(",")
        })
        .collect()
}

#[test]
fn a_causal_filter_maps_a_video_in_one_pass_with_the_two_pass_estimates() {
    if !ffmpeg_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // A scene brightening by steps, with a blink in the middle; and a single frame.
    let frames: Vec<Vec<f32>> = (0..9)
        .map(|i| {
            scene(
                200.0 * 1.25f32.powi(i),
                if i == 4 { 20000.0 } else { 3000.0 },
            )
        })
        .collect();
    let clip = dir.path().join("pq.mkv");
    make_pq_video(&clip, &frames, 24, false);
    let one = dir.path().join("one.mkv");
    make_pq_video(&one, &frames[..1], 24, false);
    std::fs::create_dir(dir.path().join("png")).unwrap();
    let pattern = format!("{}/png/%04d.png", dir.path().display());
    for (input, filter) in [
        (&clip, "--filter=causal"),
        (&clip, "--no-temporal"),
        (&one, "--filter=causal"),
    ] {
        // Video out: one pass, said with -v.
        let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
        let out = dir.path().join("out.mp4");
        let o = hdrtm_os([
            "sequence".as_ref(),
            input.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            filter.as_ref(),
            "--params-out".as_ref(),
            a.as_os_str(),
            "-v".as_ref(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("in one pass"), "{}", stderr(&o));
        let (s, _) = probe(&out);
        assert_eq!(
            s["nb_read_frames"],
            if input == &one { "1" } else { "9" },
            "{filter}"
        );
        // Pictures out: the two passes. The same estimates, own and filtered, to the digit.
        let o = hdrtm_os([
            "sequence".as_ref(),
            input.as_os_str(),
            "-o".as_ref(),
            pattern.as_ref(),
            filter.as_ref(),
            "--params-out".as_ref(),
            b.as_os_str(),
            "--force".as_ref(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            estimates_without_outputs(&a),
            estimates_without_outputs(&b),
            "{filter} {}",
            input.display()
        );
    }
    // The zero-lag filter needs every frame first: two passes.
    let out = dir.path().join("zl.mp4");
    let o = hdrtm_os([
        "sequence".as_ref(),
        clip.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "-v".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("in one pass"), "{}", stderr(&o));
}
