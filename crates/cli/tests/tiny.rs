//! Every subcommand on degenerate sizes (1×1, 2×2, 8×8, 1×100000, 100000×1): an answer or an
//! error, never a panic (exit status 101, or "panicked" on stderr).

mod common;
use common::*;
use hdrtm_core::operators::Operator;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// A `w × h` PFM over three decades of luminance, in `dir`.
fn input(dir: &Path, w: usize, h: usize) -> std::path::PathBuf {
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let l = 10f32.powf(3.0 * ((x + y) % 7) as f32 / 7.0 - 1.0);
            rgb.extend_from_slice(&[l, 0.8 * l, 1.2 * l]);
        }
    }
    let p = dir.join(format!("in{w}x{h}.pfm"));
    write_pfm(&p, w, h, &rgb);
    p
}

/// Runs `hdrtm args` and checks it did not panic; returns its exit status.
fn run(what: &str, args: &[&std::ffi::OsStr]) -> i32 {
    let o: Output = hdrtm_os(args);
    let err = stderr(&o);
    assert!(
        o.status.code() != Some(101) && !err.contains("panicked"),
        "{what}: panicked\n{err}"
    );
    o.status
        .code()
        .unwrap_or_else(|| panic!("{what}: killed by a signal\n{err}"))
}

/// GET `target` from `addr`: the status code.
fn http_status(addr: &str, target: &str) -> u16 {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    write!(
        s,
        "GET {target} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).unwrap();
    let head = String::from_utf8_lossy(&buf[..buf.len().min(64)]).into_owned();
    head.split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no HTTP status in {head:?}"))
}

/// `hdrtm view --port 0 input`: the page's info and a preview are served, and the server does
/// not panic (black box: the printed URL and HTTP only).
fn view(input: &Path, what: &str) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(["view", "--port", "0"])
        .arg(input)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line.trim().strip_prefix("http://").map(str::to_string);
    let statuses = url.as_ref().and_then(|u| {
        let (addr, token) = u.split_once("/?t=")?;
        Some([
            http_status(addr, &format!("/api/info?t={token}")),
            http_status(addr, &format!("/api/preview?t={token}&img=0")),
        ])
    });
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{what}: view panicked\n{err}");
    let statuses = statuses.unwrap_or_else(|| panic!("{what}: no URL printed: {line:?}\n{err}"));
    assert_eq!(
        statuses,
        [200, 200],
        "{what}: /api/info, /api/preview\n{err}"
    );
}

fn check(w: usize, h: usize) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inp = input(d, w, h);
    let i = inp.as_os_str();
    let what = format!("{w}×{h}");
    let os = |s: &str| std::ffi::OsString::from(s);
    let out = |name: &str| d.join(name).into_os_string();

    for ext in ["png", "exr", "pfm", "hdr", "jpg"] {
        let o = out(&format!("out.{ext}"));
        let code = run(&format!("{what} → .{ext}"), &[i, &os("-o"), &o]);
        // JPEG stops at 65535 pixels a side: an error naming the limit.
        let want = if ext == "jpg" && w.max(h) > 65535 {
            1
        } else {
            0
        };
        assert_eq!(code, want, "{what} → .{ext}");
    }
    assert_eq!(
        run(&what, &[i, &os("--print-params")]),
        0,
        "{what} --print-params"
    );
    assert_eq!(
        run(&what, &[i, &os("-o"), &out("j.png"), &os("--json")]),
        0,
        "{what} --json"
    );
    for op in Operator::ALL {
        let o = out(&format!("{}.png", op.name()));
        let code = run(
            &format!("{what} --operator {}", op.name()),
            &[i, &os("-o"), &o, &os("--operator"), &os(op.name())],
        );
        assert_eq!(code, 0, "{what} --operator {}", op.name());
    }
    let seq = d.join("seq_{stem}.png").into_os_string();
    assert_eq!(
        run(&what, &[&os("sequence"), i, &os("-o"), &seq]),
        0,
        "{what} sequence"
    );
    // TMQI needs 161×161 pixels: every size here is an error saying so.
    let png = out("out.png");
    assert_eq!(run(&what, &[&os("score"), i, &png]), 1, "{what} score");
    for max in ["640", "0"] {
        let sheet = out(&format!("sheet{max}.png"));
        let code = run(
            &format!("{what} compare --max-size {max}"),
            &[
                &os("compare"),
                i,
                &os("-o"),
                &sheet,
                &os("--max-size"),
                &os(max),
            ],
        );
        // Unscaled, a 100000-pixel side makes a sheet too large to draw: an error.
        let want = if max == "0" && w.max(h) > 65535 { 1 } else { 0 };
        assert_eq!(code, want, "{what} compare --max-size {max}");
    }
    view(&inp, &what);
}

#[test]
fn one_by_one() {
    check(1, 1);
}

#[test]
fn two_by_two() {
    check(2, 2);
}

#[test]
fn eight_by_eight() {
    check(8, 8);
}

#[test]
fn one_column_100000_tall() {
    check(1, 100_000);
}

#[test]
fn one_row_100000_wide() {
    check(100_000, 1);
}
