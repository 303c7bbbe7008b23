//! `hdrtm view`: the server started as a process (`--port 0`, the printed URL parsed), spoken
//! to over plain HTTP/1.1 on loopback.

mod common;
use common::*;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

struct Server {
    child: Child,
    addr: String,
    token: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    fn png_size(&self) -> (u32, u32) {
        assert_eq!(self.status, 200, "{}", self.text());
        assert_eq!(self.header("Content-Type"), Some("image/png"));
        let dec = png::Decoder::new(std::io::Cursor::new(&self.body));
        let r = dec.read_info().expect("a PNG");
        (r.info().width, r.info().height)
    }
}

/// The binary: `$HDRTM_BIN` (to time an optimised build), else this build's.
fn binary() -> PathBuf {
    std::env::var_os("HDRTM_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_hdrtm")))
}

fn start(cwd: &Path, args: &[&str]) -> Server {
    let mut child = Command::new(binary())
        .current_dir(cwd)
        .arg("view")
        .args(["--port", "0"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hdrtm view");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let line = line.trim();
    let rest = line
        .strip_prefix("http://")
        .unwrap_or_else(|| panic!("no URL printed: '{line}'"));
    let (addr, token) = rest.split_once("/?t=").expect("URL with the token");
    assert!(addr.starts_with("127.0.0.1:"), "{addr}");
    assert_eq!(token.len(), 32);
    Server {
        child,
        addr: addr.to_string(),
        token: token.to_string(),
    }
}

impl Server {
    fn raw(&self, request: &[u8]) -> Reply {
        let mut s = TcpStream::connect(&self.addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
        s.write_all(request).unwrap();
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).unwrap();
        parse_reply(&buf)
    }

    /// GET `path?t=TOKEN&query`, failing when the reply takes `limit` or longer; the time.
    fn get_within(&self, path: &str, query: &str, limit: Duration) -> Duration {
        let t = std::time::Instant::now();
        let mut s = TcpStream::connect_timeout(&self.addr.parse().unwrap(), limit)
            .unwrap_or_else(|e| panic!("{path}: cannot connect: {e}"));
        s.set_read_timeout(Some(limit)).unwrap();
        write!(
            s,
            "GET {path}?t={}&{query} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            self.token, self.addr
        )
        .unwrap();
        let mut buf = Vec::new();
        s.read_to_end(&mut buf)
            .unwrap_or_else(|e| panic!("{path}: no reply within {limit:?}: {e}"));
        let took = t.elapsed();
        let r = parse_reply(&buf);
        assert_eq!(r.status, 200, "{path}: {}", r.text());
        assert!(took < limit, "{path} took {took:?}");
        took
    }

    /// GET `target` exactly as written (no normalisation).
    fn get_raw(&self, target: &str, extra_headers: &str) -> Reply {
        self.raw(
            format!(
                "GET {target} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n{extra_headers}\r\n",
                self.addr
            )
            .as_bytes(),
        )
    }

    /// GET `path?t=TOKEN&query`.
    fn get(&self, path: &str, query: &str) -> Reply {
        let sep = if query.is_empty() { "" } else { "&" };
        self.get_raw(&format!("{path}?t={}{sep}{query}", self.token), "")
    }

    fn post(&self, path: &str, body: &[u8]) -> Reply {
        let mut req = format!(
            "POST {path}?t={} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            self.token,
            self.addr,
            body.len()
        )
        .into_bytes();
        req.extend_from_slice(body);
        self.raw(&req)
    }

    fn export(&self, query: &str, path: &str, overwrite: bool) -> Reply {
        let body = serde_json::json!({ "query": query, "path": path, "overwrite": overwrite });
        self.post("/api/export", body.to_string().as_bytes())
    }
}

fn parse_reply(buf: &[u8]) -> Reply {
    let end = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("end of headers");
    let head = String::from_utf8_lossy(&buf[..end]).into_owned();
    let mut lines = head.split("\r\n");
    let status: u16 = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let mut body = buf[end + 4..].to_vec();
    let chunked = headers.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("Transfer-Encoding") && v.eq_ignore_ascii_case("chunked")
    });
    if chunked {
        let mut out = Vec::new();
        let mut rest = &body[..];
        loop {
            let nl = rest.windows(2).position(|w| w == b"\r\n").unwrap();
            let size = usize::from_str_radix(std::str::from_utf8(&rest[..nl]).unwrap().trim(), 16)
                .unwrap();
            if size == 0 {
                break;
            }
            out.extend_from_slice(&rest[nl + 2..nl + 2 + size]);
            rest = &rest[nl + 2 + size + 2..];
        }
        body = out;
    }
    Reply {
        status,
        headers,
        body,
    }
}

/// A 600×300 PFM with six decades of luminance, named `name` in `dir`.
fn scene(dir: &Path, name: &str, width: usize, height: usize) -> PathBuf {
    let mut v = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let l = 10f32.powf(6.0 * x as f32 / width as f32 - 3.0);
            let t = y as f32 / height as f32;
            v.extend_from_slice(&[l * (0.6 + t), l, l * (1.4 - t)]);
        }
    }
    let p = dir.join(name);
    write_pfm(&p, width, height, &v);
    p
}

#[test]
fn token_is_required_by_every_route() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 64, 32);
    let s = start(dir.path(), &["a.pfm"]);
    for target in ["/", "/app.js", "/api/info", "/api/preview?img=0", "/nope"] {
        let r = s.get_raw(target, "");
        assert_eq!(r.status, 403, "{target} without the token");
    }
    let wrong = "0".repeat(32);
    assert_eq!(s.get_raw(&format!("/api/info?t={wrong}"), "").status, 403);
    let r = s.get_raw(&format!("/?t={}", s.token), "");
    assert_eq!(r.status, 200);
    assert!(r.text().contains("<script src=\"app.js\">"));
    let cookie = r.header("Set-Cookie").expect("the page sets the cookie");
    assert!(cookie.contains("HttpOnly") && cookie.contains(&s.token));
    // The cookie alone is enough (for the page's own requests).
    let r = s.get_raw("/api/info", &format!("Cookie: hdrtm_token={}\r\n", s.token));
    assert_eq!(r.status, 200, "{}", r.text());
    let info: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert_eq!(info["inputs"][0]["name"], "a.pfm");
    // Every operator is listed; the reference operators that are not implemented are
    // marked unavailable, the paper's is available.
    let ops = info["operators"].as_array().unwrap();
    assert_eq!(ops.len(), hdrtm_core::operators::Operator::ALL.len());
    assert_eq!(ops[0]["name"], "barladian2005");
    assert_eq!(ops[0]["available"], true);
    // No path of an input is given out.
    assert!(!r
        .text()
        .contains(&dir.path().join("a.pfm").display().to_string()));
}

#[test]
fn traversal_and_unknown_inputs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 64, 32);
    std::fs::write(dir.path().join("secret.txt"), "SECRET-CONTENT").unwrap();
    let s = start(dir.path(), &["a.pfm"]);
    let t = &s.token;
    for target in [
        format!("/../secret.txt?t={t}"),
        format!("/%2e%2e/secret.txt?t={t}"),
        format!("/%2E%2E%2Fsecret.txt?t={t}"),
        format!("/app.js/../../secret.txt?t={t}"),
        format!("{}/secret.txt?t={t}", dir.path().display()),
        format!("/etc/passwd?t={t}"),
        format!("//etc/passwd?t={t}"),
        format!("/a.pfm?t={t}"),
        format!("/api/thumb?t={t}&img=../secret.txt"),
        format!("/api/thumb?t={t}&img=%2e%2e%2fsecret.txt"),
        format!(
            "/api/preview?t={t}&img={}",
            dir.path().join("a.pfm").display()
        ),
        format!("/api/preview?t={t}&img=1"),
        format!("/api/preview?t={t}&img=-1"),
        format!("/api/preview?t={t}&img=99999999999999999999999"),
    ] {
        let r = s.get_raw(&target, "");
        assert!(
            r.status == 404 || r.status == 400,
            "{target}: {} {}",
            r.status,
            r.text()
        );
        assert!(!r.text().contains("SECRET"), "{target}");
    }
    // Ids out of range are named.
    let r = s.get("/api/preview", "img=1");
    assert!(r.text().contains("img"), "{}", r.text());
    // Exports stay inside the export directory.
    let outside = dir.path().parent().unwrap();
    let name = format!(
        "{}-escape.png",
        dir.path().file_name().unwrap().to_string_lossy()
    );
    for path in [
        format!("../{name}"),
        format!("sub/../../{name}"),
        outside.join(&name).display().to_string(),
        format!("./../{name}"),
        format!("nodir/{name}"),
    ] {
        let path = path.as_str();
        let r = s.export("img=0", path, false);
        assert_eq!(r.status, 400, "{path}: {}", r.text());
        assert!(r.text().contains("path"), "{path}: {}", r.text());
    }
    assert!(!outside.join(&name).exists());
}

#[test]
fn parameters_are_validated_and_named() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 64, 32);
    let s = start(dir.path(), &["a.pfm"]);
    for (query, name) in [
        ("white_display=2", "white_display"),
        ("max_contrast=abc", "max_contrast"),
        ("display_adaptation=-1", "display_adaptation"),
        ("saturation=inf", "saturation"),
        ("sample_fraction=0", "sample_fraction"),
        ("luminance_weights=1,2", "luminance_weights"),
        ("adaptation=0", "adaptation"),
        ("no_such=1", "no_such"),
        ("op=nonsense", "op"),
        ("max_contrast=%zz", "malformed"),
    ] {
        for path in ["/api/preview", "/api/analysis", "/api/command"] {
            let r = s.get(path, query);
            assert_eq!(r.status, 400, "{path}?{query}: {}", r.text());
            assert!(r.text().contains(name), "{path}?{query}: {}", r.text());
        }
    }
    let r = s.get("/api/preview", "mode=sideways");
    assert_eq!(r.status, 400);
    assert!(r.text().contains("mode"), "{}", r.text());
    let r = s.get("/api/tile", "z=9&x=0&y=0");
    assert_eq!(r.status, 400);
    assert!(r.text().contains('z'), "{}", r.text());
    let r = s.get("/api/pixel", "x=64&y=0");
    assert_eq!(r.status, 400);
    // A valid change is taken, and changes the estimate's curve but not the samples.
    let a: serde_json::Value = serde_json::from_slice(&s.get("/api/analysis", "").body).unwrap();
    let b: serde_json::Value =
        serde_json::from_slice(&s.get("/api/analysis", "max_contrast=30&adaptation=5").body)
            .unwrap();
    assert_eq!(b["estimate"]["adaptation"], 5.0);
    assert_ne!(a["curve"], b["curve"]);
    assert_eq!(a["histogram"]["bins"], b["histogram"]["bins"]);
    // The command line carries exactly the non-default flags.
    let r = s.get("/api/command", "max_contrast=30&adaptation=5&out=x.png");
    assert_eq!(r.text(), "hdrtm a.pfm -o x.png --cmax 30 --adaptation 5");
}

#[test]
fn preview_tiles_thumbnails_and_pixels() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 600, 300);
    scene(dir.path(), "b.pfm", 40, 20);
    let s = start(dir.path(), &["a.pfm", "b.pfm", "--preview-size", "200"]);
    // 600×300 reduced by 3.
    assert_eq!(s.get("/api/preview", "").png_size(), (200, 100));
    assert_eq!(s.get("/api/preview", "mode=false").png_size(), (200, 100));
    assert_eq!(s.get("/api/preview", "img=1").png_size(), (40, 20));
    // Level 0: full resolution, 256² tiles, smaller at the edges.
    assert_eq!(s.get("/api/tile", "z=0&x=0&y=0").png_size(), (256, 256));
    assert_eq!(s.get("/api/tile", "z=0&x=2&y=1").png_size(), (88, 44));
    // Level 1: 512² image pixels per tile, halved.
    assert_eq!(s.get("/api/tile", "z=1&x=1&y=0").png_size(), (44, 150));
    // Level 2, the last: the whole image in one tile.
    assert_eq!(s.get("/api/tile", "z=2&x=0&y=0").png_size(), (150, 75));
    assert_eq!(s.get("/api/tile", "z=3&x=0&y=0").status, 400);
    assert_eq!(s.get("/api/tile", "z=0&x=3&y=0").status, 400);
    assert_eq!(
        s.get("/api/tile", "z=0&x=0&y=0&mode=false").png_size(),
        (256, 256)
    );
    // Thumbnails: from the preview, by a whole factor, long side at most 160.
    assert_eq!(s.get("/api/thumb", "img=0").png_size(), (100, 50));
    // The tile differs from its neighbour under another parameter value.
    assert_ne!(
        s.get("/api/tile", "z=0&x=0&y=0").body,
        s.get("/api/tile", "z=0&x=0&y=0&max_contrast=20").body
    );
    // Pixel (300, 0): luminance 10^(6·300/600 − 3) = 1 unit, ×179 cd/m².
    let p: serde_json::Value =
        serde_json::from_slice(&s.get("/api/pixel", "x=300&y=0").body).unwrap();
    let lw = p["world_luminance"].as_f64().unwrap();
    // Row 0 is tinted (0.6, 1, 1.4): 0.252·0.6 + 0.664 + 0.084·1.4 = 0.9328.
    assert!((lw / 179.0 - 0.9328).abs() < 1e-4, "{lw}");
    let d = p["display"].as_array().unwrap();
    assert!(d.iter().all(|v| (0.0..=1.0).contains(&v.as_f64().unwrap())));
    // A reference operator that is not implemented yet is a clear 400, not a crash.
    let r = s.get("/api/preview", "op=fattal2002");
    assert!(r.status == 200 || r.status == 400, "{}", r.status);
}

/// The bytes from a JPEG's first SOS marker to its first EOI: the entropy-coded image.
fn jpeg_scan(b: &[u8]) -> &[u8] {
    let at = |from: usize, m: &[u8]| from + b[from..].windows(2).position(|w| w == m).unwrap();
    let sos = at(0, &[0xff, 0xda]);
    &b[sos..at(sos, &[0xff, 0xd9]) + 2]
}

#[test]
fn export_writes_gain_maps_and_tagged_spaces() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 120, 60);
    let s = start(dir.path(), &["a.pfm"]);
    let post = |body: serde_json::Value| s.post("/api/export", body.to_string().as_bytes());
    // The gain-map JPEG's primary image is the plain JPEG export, scan for scan.
    let r = s.export("img=0&max_contrast=40", "plain.jpg", false);
    assert_eq!(r.status, 200, "{}", r.text());
    let r = post(serde_json::json!({
        "query": "img=0&max_contrast=40", "path": "hdr.jpg", "gain_map": true,
    }));
    assert_eq!(r.status, 200, "{}", r.text());
    let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert!(
        v["command"]
            .as_str()
            .unwrap()
            .ends_with("a.pfm -o hdr.jpg --cmax 40 --gain-map"),
        "{v}"
    );
    let plain = std::fs::read(dir.path().join("plain.jpg")).unwrap();
    let hdr = std::fs::read(dir.path().join("hdr.jpg")).unwrap();
    assert_eq!(jpeg_scan(&hdr), jpeg_scan(&plain));
    let has = |hay: &[u8], n: &[u8]| hay.windows(n.len()).any(|w| w == n);
    assert!(has(&hdr, b"hdrgm:Version") && has(&hdr, b"MPF\0"));
    assert!(hdr.len() > plain.len() + 100);
    // A Display P3 PNG carries its profile and cICP, and the command says so.
    let r = post(serde_json::json!({
        "query": "img=0", "path": "p3.png", "space": "display-p3",
    }));
    assert_eq!(r.status, 200, "{}", r.text());
    let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert!(
        v["command"]
            .as_str()
            .unwrap()
            .ends_with("--output-space display-p3"),
        "{v}"
    );
    let p3 = std::fs::read(dir.path().join("p3.png")).unwrap();
    assert!(has(&p3, b"iCCP") && has(&p3, b"cICP"));
    // Refusals: an unknown space, a gain map from another operator, a gain map in PNG;
    // nothing is written.
    for (body, says) in [
        (
            serde_json::json!({"query": "img=0", "path": "x.png", "space": "acescg"}),
            "space",
        ),
        (
            serde_json::json!({"query": "img=0&op=reinhard2002", "path": "x.jpg", "gain_map": true}),
            "default operator",
        ),
        (
            serde_json::json!({"query": "img=0", "path": "x.png", "gain_map": true}),
            "JPEG",
        ),
    ] {
        let r = post(body.clone());
        assert_eq!(r.status, 400, "{body}: {}", r.text());
        assert!(r.text().contains(says), "{body}: {}", r.text());
    }
    assert!(!dir.path().join("x.png").exists() && !dir.path().join("x.jpg").exists());
}

#[test]
fn hdr_preview_is_a_gain_map_jpeg_of_the_preview() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 600, 300);
    let s = start(dir.path(), &["a.pfm", "--preview-size", "200"]);
    let r = s.get("/api/gainmap", "max_contrast=40");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("Content-Type"), Some("image/jpeg"));
    let has = |n: &[u8]| r.body.windows(n.len()).any(|w| w == n);
    assert!(has(b"hdrgm:Version") && has(b"MPF\0") && has(b"urn:iso:std:iso:ts:21496:-1"));
    let num = |r: &Reply, k: &str| r.header(k).unwrap().parse::<f64>().unwrap();
    let h = num(&r, "X-Headroom");
    assert!((1.0..=3.0).contains(&h), "{h}");
    assert!(num(&r, "X-Gain-Max") > num(&r, "X-Gain-Min"));
    // Its primary picture is the preview the page draws (same settings), within the JPEG's
    // loss: the SDR picture of an HDR preview is the SDR preview.
    let mut dec = zune_jpeg::JpegDecoder::new(std::io::Cursor::new(&r.body));
    let primary = dec.decode().expect("the primary decodes");
    let info = dec.info().unwrap();
    assert_eq!((info.width, info.height), (200, 100));
    let p = s.get("/api/preview", "max_contrast=40");
    let png = png::Decoder::new(std::io::Cursor::new(&p.body));
    let mut reader = png.read_info().unwrap();
    let mut want = vec![0u8; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut want).unwrap();
    assert_eq!(primary.len(), want.len());
    let diff: Vec<i32> = primary
        .iter()
        .zip(&want)
        .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
        .collect();
    let mean = f64::from(diff.iter().sum::<i32>()) / diff.len() as f64;
    assert!(mean < 1.5, "mean |JPEG − PNG| {mean}");
    // Another headroom is kept; a bad one, another operator: 400 with the reason.
    let r2 = s.get("/api/gainmap", "headroom=2");
    assert_eq!(r2.status, 200, "{}", r2.text());
    assert_eq!(num(&r2, "X-Headroom"), 2.0);
    for (q, says) in [
        ("headroom=9", "headroom"),
        ("headroom=abc", "headroom"),
        ("op=reinhard2002", "default operator"),
    ] {
        let r = s.get("/api/gainmap", q);
        assert_eq!(r.status, 400, "{q}: {}", r.text());
        assert!(r.text().contains(says), "{q}: {}", r.text());
    }
}

/// A flat (uncompressed) Radiance picture tagged with Display P3's primaries: the left half
/// a grey ramp over two decades, the right half P3's pure green (0, 0.3, 0).
fn p3_rgbe(dir: &Path, width: usize, height: usize) -> PathBuf {
    let mut v = format!(
        "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nPRIMARIES= 0.680 0.320 0.265 0.690 0.150 0.060 0.3127 0.3290\n\n-Y {height} +X {width}\n"
    )
    .into_bytes();
    let rgbe = |c: [f32; 3]| -> [u8; 4] {
        let m = c[0].max(c[1]).max(c[2]);
        if m < 1e-32 {
            return [0; 4];
        }
        let e = m.log2().floor() as i32 + 1;
        let scale = 256.0 / 2f32.powi(e);
        [
            (c[0] * scale) as u8,
            (c[1] * scale) as u8,
            (c[2] * scale) as u8,
            (e + 128) as u8,
        ]
    };
    for _ in 0..height {
        for x in 0..width {
            let c = if x < width / 2 {
                [10f32.powf(2.0 * x as f32 / (width / 2) as f32 - 1.5); 3]
            } else {
                [0.0, 0.3, 0.0]
            };
            v.extend(rgbe(c));
        }
    }
    let path = dir.join("p3.hdr");
    std::fs::write(&path, v).unwrap();
    path
}

fn decode_png(r: &Reply) -> (Vec<u8>, bool, bool) {
    assert_eq!(r.status, 200, "{}", r.text());
    let has = |n: &[u8]| r.body.windows(n.len()).any(|w| w == n);
    let mut reader = png::Decoder::new(std::io::Cursor::new(&r.body))
        .read_info()
        .unwrap();
    let mut px = vec![0u8; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut px).unwrap();
    (px, has(b"iCCP") && has(b"cICP"), has(b"sRGB"))
}

#[test]
fn a_wide_input_shows_its_colours_on_a_display_p3_canvas() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (40, 10);
    p3_rgbe(dir.path(), w, h);
    let green = |px: &[u8]| -> Vec<[u8; 3]> {
        (0..h)
            .flat_map(|y| (w / 2 + 2..w).map(move |x| (y * w + x) * 3))
            .map(|i| [px[i], px[i + 1], px[i + 2]])
            .collect()
    };
    let s = start(dir.path(), &["p3.hdr"]);
    // On a Display P3 canvas, P3's green stays pure: the wide working space kept it.
    let (p3, tagged, _) = decode_png(&s.get("/api/preview", "space=display-p3"));
    assert!(tagged, "a Display P3 preview carries its profile and cICP");
    for c in green(&p3) {
        assert!(
            c[1] > 100 && c[0] <= 3 && c[2] <= 3,
            "P3 green on a P3 canvas: {c:?}"
        );
    }
    // The tile at full resolution is the same picture (the preview is the whole image here).
    let (tile, _, _) = decode_png(&s.get("/api/tile", "z=0&x=0&y=0&space=display-p3"));
    assert_eq!(tile, p3);
    // On an sRGB canvas: tagged sRGB, green brought into sRGB (toward grey), still green.
    let (srgb, tagged, is_srgb) = decode_png(&s.get("/api/preview", ""));
    assert!(!tagged && is_srgb);
    for c in green(&srgb) {
        assert!(c[1] > c[0] + 60 && c[1] > c[2] + 60, "{c:?}");
    }
    // The sRGB export of the wide input is the command line's output (the file pipeline,
    // wide working space), pixel for pixel within a level; the greys are neutral.
    let r = s.export("img=0", "wide.png", false);
    assert_eq!(r.status, 200, "{}", r.text());
    let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert!(
        !v["command"].as_str().unwrap().contains("--working-space"),
        "{v}"
    );
    let cli = dir.path().join("cli.png");
    let o = Command::new(binary())
        .args(["p3.hdr", "-o", cli.to_str().unwrap(), "-q"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &Path| {
        let mut reader =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()))
                .read_info()
                .unwrap();
        let mut px = vec![0u8; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut px).unwrap();
        px
    };
    let (a, b) = (read(&dir.path().join("wide.png")), read(&cli));
    let worst = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
    assert!(worst <= 1, "export against the CLI: {worst} levels");
    // The canvas's space is checked.
    let r = s.get("/api/preview", "space=rec2020");
    assert_eq!(r.status, 400);
    assert!(r.text().contains("space"), "{}", r.text());
    drop(s);
    // With --working-space rec709 the input is clipped to Rec. 709 first: on the P3 canvas
    // the green is sRGB's green, which has red and blue in P3; the command says so.
    let s = start(dir.path(), &["p3.hdr", "--working-space", "rec709"]);
    let (p3, _, _) = decode_png(&s.get("/api/preview", "space=display-p3"));
    for c in green(&p3) {
        assert!(c[0] >= 20 && c[2] >= 20, "clipped first: {c:?}");
    }
    let cmd = s.get("/api/command", "");
    assert!(
        cmd.text().ends_with("--working-space rec709"),
        "{}",
        cmd.text()
    );
}

#[test]
fn export_is_atomic_and_never_overwrites_an_input() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 300, 120);
    // An input whose name looks like an output (formats are detected from the bytes).
    scene(dir.path(), "in.png", 30, 20);
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.path().join("in.png"), dir.path().join("link.png")).unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let s = start(dir.path(), &["a.pfm", "in.png"]);
    let before = std::fs::read(dir.path().join("in.png")).unwrap();
    for (path, img) in [("in.png", 1), ("in.png", 0), ("link.png", 1)] {
        #[cfg(not(unix))]
        if path == "link.png" {
            continue;
        }
        let r = s.export(&format!("img={img}"), path, true);
        assert_eq!(r.status, 400, "{path}: {}", r.text());
        assert!(r.text().contains("input"), "{}", r.text());
    }
    assert_eq!(std::fs::read(dir.path().join("in.png")).unwrap(), before);
    let r = s.export("img=0&max_contrast=40", "sub/out.png", false);
    assert_eq!(r.status, 200, "{}", r.text());
    let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    assert!(v["command"]
        .as_str()
        .unwrap()
        .ends_with("a.pfm -o sub/out.png --cmax 40"));
    let (w, h, ch, depth, _) = read_png(&dir.path().join("sub/out.png"));
    assert_eq!((w, h, ch, depth), (300, 120, 3, 8));
    // No temporary file is left behind.
    for d in [dir.path().to_path_buf(), dir.path().join("sub")] {
        for e in std::fs::read_dir(d).unwrap() {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!n.contains("hdrtm-tmp"), "{n}");
        }
    }
    // An existing file needs overwrite.
    let r = s.export("img=0", "sub/out.png", false);
    assert_eq!(r.status, 400);
    assert!(r.text().contains("exists"), "{}", r.text());
    assert_eq!(s.export("img=0", "sub/out.png", true).status, 200);
    assert_eq!(s.export("img=0", "out.jpg", false).status, 200);
    assert!(dir.path().join("out.jpg").is_file());
    // Other extensions and bad parameters are refused.
    assert_eq!(s.export("img=0", "out.hdr", false).status, 400);
    let r = s.export("img=0&saturation=99", "bad.png", false);
    assert_eq!(r.status, 400);
    assert!(r.text().contains("saturation"));
    assert!(!dir.path().join("bad.png").exists());
    // Bodies are bounded.
    let big = vec![b' '; 70 << 10];
    assert_eq!(s.post("/api/export", &big).status, 413);
    assert_eq!(s.post("/api/export", b"{nonsense").status, 400);
}

#[test]
fn sequence_estimates_before_and_after_filtering() {
    let dir = tempfile::tempdir().unwrap();
    let mut names = Vec::new();
    for i in 0..6 {
        // A flash in frame 3.
        let name = format!("f{i}.pfm");
        let gain = if i == 3 { 20.0 } else { 1.0 };
        let v: Vec<f32> = (0..32 * 16)
            .flat_map(|j| {
                let l = gain * 10f32.powf((j % 32) as f32 / 8.0 - 2.0);
                [l, l, l]
            })
            .collect();
        write_pfm(&dir.path().join(&name), 32, 16, &v);
        names.push(name);
    }
    let mut args: Vec<&str> = names.iter().map(String::as_str).collect();
    args.extend(["--sequence", "--fps", "10", "--time-constant", "0.5"]);
    let s = start(dir.path(), &args);
    let r = s.get("/api/sequence", "");
    assert_eq!(r.status, 200, "{}", r.text());
    let v: serde_json::Value = serde_json::from_slice(&r.body).unwrap();
    let raw: Vec<f64> = serde_json::from_value(v["raw"]["adaptation"].clone()).unwrap();
    let filt: Vec<f64> = serde_json::from_value(v["filtered"]["adaptation"].clone()).unwrap();
    assert_eq!((raw.len(), filt.len()), (6, 6));
    // The flash is damped by the filter.
    assert!(
        filt[3] < raw[3] * 0.8 && filt[3] > raw[2],
        "{raw:?} {filt:?}"
    );
    // The view maps frame 3 with the filtered estimate.
    let a: serde_json::Value =
        serde_json::from_slice(&s.get("/api/analysis", "img=3").body).unwrap();
    assert!((a["estimate"]["adaptation"].as_f64().unwrap() - filt[3]).abs() < 1e-9 * filt[3]);
    let cmd = s.get("/api/command", "img=3").text();
    assert!(
        cmd.starts_with("hdrtm sequence f0.pfm f1.pfm") && cmd.contains("--fps 10"),
        "{cmd}"
    );
}

/// The command shown for an input whose name starts with `-` runs as it reads.
#[test]
fn copied_command_for_a_dash_name_runs() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "-x.pfm", 16, 16);
    let s = start(dir.path(), &["--", "-x.pfm"]);
    let cmd = s.get("/api/command", "max_contrast=50").text();
    assert_eq!(cmd, "hdrtm ./-x.pfm -o ./-x.png --cmax 50");
    let words: Vec<&str> = cmd.split(' ').collect();
    let o = Command::new(binary())
        .current_dir(dir.path())
        .args(&words[1..])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("-x.png").is_file());
}

/// Whether `status` is how SIGINT ends the server: 130 from the process-wide handler (which
/// removes an export's temporary on the way out).
#[cfg(unix)]
fn stopped_by_sigint(status: std::process::ExitStatus) -> bool {
    status.code() == Some(130)
}

/// Waits at most `limit` for `child` to end.
fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let t = std::time::Instant::now();
    while t.elapsed() < limit {
        if let Some(st) = child.try_wait().unwrap() {
            return Some(st);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

#[cfg(unix)]
fn sigint(child: &Child) {
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
}

#[test]
fn only_loopback_by_default_and_ctrl_c_stops() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let mut s = start(dir.path(), &["a.pfm"]);
    assert_eq!(s.get("/api/info", "").status, 200);
    #[cfg(unix)]
    {
        sigint(&s.child);
        let status = wait_for(&mut s.child, Duration::from_secs(10)).expect("stopped by SIGINT");
        assert!(stopped_by_sigint(status), "{status:?}");
    }
    // Another address warns.
    let o = Command::new(binary())
        .current_dir(dir.path())
        .args(["view", "a.pfm", "--host", "::1", "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    if let Ok(mut c) = o {
        std::thread::sleep(Duration::from_millis(1500));
        let _ = c.kill();
        let out = c.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        // ::1 is loopback: no warning; the bind may fail where IPv6 is off.
        assert!(!err.contains("warning: listening"), "{err}");
    }
}

/// Ctrl-C stops a server that slow uploads keep busy, with 130.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_server_busy_with_slow_uploads() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let mut s = start(dir.path(), &["a.pfm"]);
    let mut uploads: Vec<TcpStream> = (0..4)
        .map(|i| {
            let mut c = TcpStream::connect(&s.addr).unwrap();
            // Two with the token (their body is awaited), two without (refused unread).
            let t = if i % 2 == 0 {
                format!("?t={}", s.token)
            } else {
                String::new()
            };
            write!(
                c,
                "POST /api/export{t} HTTP/1.1\r\nHost: {}\r\nContent-Length: 60000\r\n\r\n",
                s.addr
            )
            .unwrap();
            c
        })
        .collect();
    for _ in 0..3 {
        for c in &mut uploads {
            let _ = c.write_all(&[b'x'; 100]);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    sigint(&s.child);
    let status = wait_for(&mut s.child, Duration::from_secs(5)).expect("stopped by SIGINT");
    assert!(stopped_by_sigint(status), "{status:?}");
}

/// Only `Host` values naming this server are answered, even with the token.
#[test]
fn host_must_name_this_server() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let s = start(dir.path(), &["a.pfm"]);
    let port = s.addr.rsplit_once(':').unwrap().1;
    let get = |host_line: &str, target: &str| {
        s.raw(format!("GET {target} HTTP/1.1\r\n{host_line}Connection: close\r\n\r\n").as_bytes())
    };
    let target = format!("/api/info?t={}", s.token);
    for host in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("LOCALHOST:{port}"),
        format!("[::1]:{port}"),
    ] {
        let r = get(&format!("Host: {host}\r\n"), &target);
        assert_eq!(r.status, 200, "{host}: {}", r.text());
    }
    for host in [
        "evil.example".to_string(),
        format!("evil.example:{port}"),
        format!("localhost.evil.example:{port}"),
        "127.0.0.1".to_string(),
        format!("127.0.0.1:{}", port.parse::<u16>().unwrap().wrapping_add(1)),
        format!("10.1.2.3:{port}"),
        format!("café.example:{port}"),
    ] {
        let r = get(&format!("Host: {host}\r\n"), &target);
        assert_eq!(r.status, 403, "{host}: {}", r.text());
        assert!(r.text().contains("Host"), "{host}: {}", r.text());
    }
    // A request target naming another host overrides a good Host header.
    let r = get(
        &format!("Host: 127.0.0.1:{port}\r\n"),
        &format!("http://evil.example:{port}{target}"),
    );
    assert_eq!(r.status, 403, "{}", r.text());
    // No Host, or two.
    assert_eq!(get("", &target).status, 400);
    let two = format!("Host: 127.0.0.1:{port}\r\nHost: evil.example\r\n");
    assert_eq!(get(&two, &target).status, 400);
}

/// The resident set size of process `pid` and its peak, in bytes (Linux).
fn rss(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        let kb: u64 = line[name.len()..]
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()?;
        Some(kb << 10)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// Sends a request head with a header of `size` bytes; the status that comes back, if any,
/// and how many bytes the server took before it closed.
fn huge_header(addr: &str, size: usize) -> (Option<u16>, usize) {
    let mut c = TcpStream::connect(addr).unwrap();
    c.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut sent = 0;
    if write!(c, "GET / HTTP/1.1\r\nHost: {addr}\r\nX-Big: ").is_ok() {
        let chunk = vec![b'a'; 64 << 10];
        while sent < size {
            match c.write(&chunk[..chunk.len().min(size - sent)]) {
                Ok(n) if n > 0 => sent += n,
                _ => break,
            }
        }
    }
    let mut buf = Vec::new();
    let _ = c.read_to_end(&mut buf);
    let status = std::str::from_utf8(&buf)
        .ok()
        .and_then(|t| t.strip_prefix("HTTP/1.1 "))
        .and_then(|t| t.get(..3))
        .and_then(|t| t.parse().ok());
    (status, sent)
}

/// Request heads are capped at 16 KiB: 431, and memory does not grow with the header.
#[test]
fn oversized_request_heads_get_431() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let s = start(dir.path(), &["a.pfm"]);
    // Just under the cap is fine, with or without the token in the way.
    let pad = format!("X-Pad: {}\r\n", "p".repeat(15 << 10));
    assert_eq!(
        s.get_raw(&format!("/api/info?t={}", s.token), &pad).status,
        200
    );
    let pad = format!("X-Pad: {}\r\n", "p".repeat(17 << 10));
    assert_eq!(
        s.get_raw(&format!("/api/info?t={}", s.token), &pad).status,
        431
    );
    let long = format!("/api/info?t={}&x={}", s.token, "x".repeat(20 << 10));
    let r = s.get_raw(&long, "");
    assert!(r.status == 431 || r.status == 414, "{}", r.status);
    // 300 MB of one header: refused after a few KiB, the server stays small.
    let before = rss(s.child.id());
    let (status, sent) = huge_header(&s.addr, 300 << 20);
    assert!(sent < 300 << 20, "the server read all {sent} bytes");
    assert!(status.is_none_or(|st| st == 431), "{status:?}");
    if let (Some((_, peak0)), Some((_, peak1))) = (before, rss(s.child.id())) {
        assert!(
            peak1 < peak0 + (32 << 20),
            "peak RSS grew from {peak0} to {peak1} bytes"
        );
    }
    assert_eq!(s.get("/api/info", "").status, 200);
}

/// A body is never read before the token check, and a declared size over the cap is refused
/// unread.
#[test]
fn bodies_are_refused_before_they_are_read() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let s = start(dir.path(), &["a.pfm"]);
    for (t, want) in [(String::new(), 403), (format!("?t={}", s.token), 413)] {
        let t0 = std::time::Instant::now();
        let head = format!(
            "POST /api/export{t} HTTP/1.1\r\nHost: {}\r\nContent-Length: 10000000000\r\n\r\n",
            s.addr
        );
        let r = s.raw(head.as_bytes());
        assert_eq!(r.status, want, "{}", r.text());
        assert_eq!(r.header("Connection"), Some("close"));
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    }
    // A chunked body over the cap: 413 once the cap is passed.
    let mut req = format!(
        "POST /api/export?t={} HTTP/1.1\r\nHost: {}\r\nTransfer-Encoding: chunked\r\n\r\n",
        s.token, s.addr
    )
    .into_bytes();
    for _ in 0..20 {
        req.extend_from_slice(format!("1000\r\n{}\r\n", " ".repeat(0x1000)).as_bytes());
    }
    assert_eq!(s.raw(&req).status, 413);
}

/// An accepted body that does not arrive in time gets 408; a silent connection is closed.
#[test]
fn slow_bodies_and_silent_connections_time_out() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let s = start(dir.path(), &["a.pfm"]);
    let silent = TcpStream::connect(&s.addr).unwrap();
    let t0 = std::time::Instant::now();
    let mut c = TcpStream::connect(&s.addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    write!(
        c,
        "POST /api/export?t={} HTTP/1.1\r\nHost: {}\r\nContent-Length: 1000\r\n\r\n{{",
        s.token, s.addr
    )
    .unwrap();
    let mut buf = Vec::new();
    c.read_to_end(&mut buf).unwrap();
    let r = parse_reply(&buf);
    assert_eq!(r.status, 408, "{}", r.text());
    let waited = t0.elapsed();
    assert!(
        waited >= Duration::from_secs(9) && waited < Duration::from_secs(20),
        "{waited:?}"
    );
    // The silent one went at the header timeout, as long.
    let mut silent = silent;
    silent
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut b = [0u8; 16];
    assert_eq!(silent.read(&mut b).unwrap_or(0), 0, "still open");
    assert!(t0.elapsed() < Duration::from_secs(20));
}

/// Raises this process's soft descriptor limit to `want` where the hard limit allows
/// (`prlimit`, no unsafe code); the soft limit after.
fn raise_own_nofile(want: u64) -> u64 {
    let soft = || -> u64 {
        std::fs::read_to_string("/proc/self/limits")
            .ok()
            .and_then(|l| {
                let line = l.lines().find(|l| l.starts_with("Max open files"))?;
                line["Max open files".len()..]
                    .split_whitespace()
                    .next()?
                    .parse()
                    .ok()
            })
            .unwrap_or(1024)
    };
    if soft() < want {
        let _ = Command::new("prlimit")
            .args([
                "--pid",
                &std::process::id().to_string(),
                &format!("--nofile={want}:"),
            ])
            .status();
    }
    soft()
}

/// Issue #13, items 13–15 together: under `ulimit -n 256`, with 1000 idle connections, 8 slow
/// uploads (4 without the token, 4 with it and a body that never completes) and 300 MB
/// headers thrown at it, the server answers every authorised request within a second, and
/// its memory stays small.
#[cfg(target_os = "linux")]
#[test]
fn survives_idle_floods_slow_uploads_and_huge_headers() {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::Arc;
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 64, 32);
    let idle_wanted = 1000;
    let own = raise_own_nofile(idle_wanted as u64 + 200);
    let idle_n = idle_wanted.min(own.saturating_sub(150) as usize);
    if idle_n < idle_wanted {
        eprintln!("note: only {idle_n} idle connections: this process may open {own} files");
    }
    // Lowering a limit needs no privilege.
    let mut child = Command::new("sh")
        .current_dir(dir.path())
        .arg("-c")
        .arg("ulimit -n 256 && exec \"$0\" view --port 0 a.pfm")
        .arg(binary())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let (addr, token) = line
        .trim()
        .strip_prefix("http://")
        .unwrap()
        .split_once("/?t=")
        .unwrap();
    let s = Server {
        child,
        addr: addr.to_string(),
        token: token.to_string(),
    };
    let pid = s.child.id();
    let limits = std::fs::read_to_string(format!("/proc/{pid}/limits")).unwrap();
    let nofile = limits
        .lines()
        .find(|l| l.starts_with("Max open files"))
        .unwrap();
    assert_eq!(nofile.split_whitespace().nth(3), Some("256"), "{nofile}");
    let (_, peak0) = rss(pid).unwrap();

    let stop = Arc::new(AtomicBool::new(false));
    let refused = Arc::new(AtomicUsize::new(0));
    let mut threads = Vec::new();
    // 8 slow uploads, each reconnecting when the server closes it.
    for i in 0..8 {
        let (stop, addr, token) = (Arc::clone(&stop), s.addr.clone(), s.token.clone());
        let refused = Arc::clone(&refused);
        threads.push(std::thread::spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                let Ok(mut c) = TcpStream::connect(&addr) else { continue };
                c.set_write_timeout(Some(Duration::from_millis(500))).unwrap();
                let head = if i % 2 == 0 {
                    format!("POST /api/export HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 10000000000\r\n\r\n")
                } else {
                    format!("POST /api/export?t={token} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 60000\r\n\r\n")
                };
                if c.write_all(head.as_bytes()).is_err() {
                    continue;
                }
                while !stop.load(Ordering::SeqCst) && c.write_all(&[b'x'; 100]).is_ok() {
                    std::thread::sleep(Duration::from_millis(200));
                }
                refused.fetch_add(1, Ordering::SeqCst);
            }
        }));
    }
    // 300 MB headers, one after the other, two at a time.
    // (attempts, most bytes one attempt got to send before the server closed it)
    let header_bytes = Arc::new((AtomicUsize::new(0), AtomicUsize::new(0)));
    for _ in 0..2 {
        let (stop, addr, bytes) = (Arc::clone(&stop), s.addr.clone(), Arc::clone(&header_bytes));
        threads.push(std::thread::spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                let (_, sent) = huge_header(&addr, 300 << 20);
                bytes.0.fetch_add(1, Ordering::SeqCst);
                bytes.1.fetch_max(sent, Ordering::SeqCst);
            }
        }));
    }
    // The idle flood, over the first 2 s: connect and say nothing.
    let flood = {
        let addr: std::net::SocketAddr = s.addr.parse().unwrap();
        std::thread::spawn(move || {
            let mut idle = Vec::with_capacity(idle_n);
            for i in 0..idle_n {
                if let Ok(c) = TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
                    idle.push(c);
                }
                if i % 10 == 9 {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            idle
        })
    };
    // Authorised requests, each timed, over about 4 s of attack.
    let mut worst = Duration::ZERO;
    let mut probes = 0;
    for i in 0..16 {
        let path = if i % 4 == 3 {
            "/api/preview"
        } else {
            "/api/info"
        };
        let took = s.get_within(path, "", Duration::from_secs(1));
        worst = worst.max(took);
        probes += 1;
        std::thread::sleep(Duration::from_millis(250));
    }
    let idle = flood.join().unwrap();
    let open_fds = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| d.count())
        .unwrap_or(0);
    stop.store(true, Ordering::SeqCst);
    for t in threads {
        t.join().unwrap();
    }
    let (rss_now, peak) = rss(pid).unwrap();
    eprintln!(
        "stress: {} idle connections, 8 slow uploads (closed {} times), {} headers of 300 MB \
         (cut after at most {} KiB sent): {probes} authorised requests, slowest {:.1} ms; server: {open_fds} open \
         descriptors of 256, RSS {} MiB (peak {} MiB, {} MiB before)",
        idle.len(),
        refused.load(Ordering::SeqCst),
        header_bytes.0.load(Ordering::SeqCst),
        header_bytes.1.load(Ordering::SeqCst) >> 10,
        worst.as_secs_f64() * 1e3,
        rss_now >> 20,
        peak >> 20,
        peak0 >> 20
    );
    assert!(open_fds < 256, "{open_fds}");
    assert!(header_bytes.1.load(Ordering::SeqCst) < 64 << 20);
    assert!(
        peak < peak0 + (64 << 20),
        "peak RSS {peak} bytes, {peak0} before"
    );
    // The flood is still open on this side; the server still answers.
    assert_eq!(s.get("/api/info", "").status, 200);
    drop(idle);
}

/// Running out of descriptors does not end the listener: with room for five connections
/// (`ulimit -n 12`; the runtime, the listener and the standard streams take seven),
/// `accept` fails with EMFILE under a flood of idle connections, and the server still
/// answers every authorised request within a second.
#[cfg(target_os = "linux")]
#[test]
fn accept_survives_running_out_of_descriptors() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let mut child = Command::new("sh")
        .current_dir(dir.path())
        .arg("-c")
        // Descriptors inherited from the test runner (a jobserver's) closed: they would count.
        .arg("ulimit -n 12 && exec 3>&- 4>&- 5>&- 6>&- 7>&- 8>&- 9>&- \"$0\" view --port 0 a.pfm")
        .arg(binary())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let (addr, token) = line
        .trim()
        .strip_prefix("http://")
        .unwrap()
        .split_once("/?t=")
        .unwrap();
    let mut s = Server {
        child,
        addr: addr.to_string(),
        token: token.to_string(),
    };
    let flood: Vec<TcpStream> = (0..200)
        .filter_map(|_| TcpStream::connect(&s.addr).ok())
        .collect();
    for _ in 0..5 {
        s.get_within("/api/info", "", Duration::from_secs(1));
    }
    drop(flood);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(s.get("/api/info", "").status, 200);
    let _ = s.child.kill();
    let _ = s.child.wait();
    let mut err = String::new();
    s.child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    // The flood did run the server out of descriptors.
    assert!(
        err.contains("accept: ") && err.contains("holding at most"),
        "{err}"
    );
}

/// `view` decodes under limits of its own, far below the main command's: a tiny file that
/// claims a huge picture is refused, the limit named.
#[test]
fn view_refuses_inputs_over_its_own_limits() {
    let dir = tempfile::tempdir().unwrap();
    // Radiance headers (and one scanline) claiming 16000² (3 GB as floats, under the main
    // command's 16 GiB) and 20000² (over 2^28 pixels).
    for (name, size, what) in [
        ("wide.hdr", 16000, "allocation"),
        ("huge.hdr", 20000, "pixel count"),
    ] {
        let mut f =
            format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {size} +X {size}\n").into_bytes();
        f.extend_from_slice(&[2, 2, (size >> 8) as u8, size as u8]);
        std::fs::write(dir.path().join(name), &f).unwrap();
        let t = std::time::Instant::now();
        let o = Command::new(binary())
            .current_dir(dir.path())
            .args(["view", "--port", "0", name])
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains(what) && err.contains("--limits"),
            "{name}: {err}"
        );
        assert!(t.elapsed() < Duration::from_secs(10));
    }
    // --limits is parsed as the main command's: what it names replaces view's defaults.
    let a = scene(dir.path(), "a.pfm", 64, 32);
    let a = a.to_str().unwrap();
    let o = hdrtm(&["view", "--port", "0", "--limits", "pixels=1000", a]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("pixel count"), "{}", stderr(&o));
    let o = hdrtm(&["view", "--port", "0", "--limits", "depth=3", a]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--limits"), "{}", stderr(&o));
}

/// The URL goes to stdout with its errors checked: a full disk is exit 1 with a message, a
/// closed pipe exit 1 without a word; never a panic.
#[cfg(target_os = "linux")]
#[test]
fn url_write_errors_end_the_server_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 16, 16);
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let mut c = Command::new(binary())
        .current_dir(dir.path())
        .args(["view", "--port", "0", "a.pfm"])
        .stdout(full)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let st = wait_for(&mut c, Duration::from_secs(20)).expect("ends");
    let mut err = String::new();
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(st.code(), Some(1), "{err}");
    assert!(
        err.contains("hdrtm: error: cannot write to standard output"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // A closed pipe: the reader is gone before the URL is written.
    let mut c = Command::new(binary())
        .current_dir(dir.path())
        .args(["view", "--port", "0", "a.pfm"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let st = wait_for(&mut c, Duration::from_secs(20)).expect("ends");
    let mut err = String::new();
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(st.code(), Some(1), "{err}");
    assert_eq!(err, "");
}

/// The preview latency: a parameter change on a 3840×2160 input (preview 1920×1080), timed
/// over 20 changes. `HDRTM_BIN=target/release/hdrtm cargo test -p hdrtm-cli --test view --
/// --ignored --nocapture preview_latency` times an optimised binary.
#[test]
#[ignore]
fn preview_latency() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "big.pfm", 3840, 2160);
    let s = start(dir.path(), &["big.pfm"]);
    assert_eq!(s.get("/api/preview", "").png_size(), (1920, 1080));
    let mut server_ms = Vec::new();
    let mut wall_ms = Vec::new();
    for i in 0..20 {
        let t = std::time::Instant::now();
        let r = s.get("/api/preview", &format!("max_contrast={}", 40 + i));
        wall_ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(r.status, 200);
        server_ms.push(r.header("X-Render-Ms").unwrap().parse::<f64>().unwrap());
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "preview 1920×1080 after a parameter change: median {:.1} ms on the server, {:.1} ms \
         with the transfer (min {:.1}, max {:.1})",
        median(&mut server_ms),
        median(&mut wall_ms.clone()),
        wall_ms.iter().copied().fold(f64::INFINITY, f64::min),
        wall_ms.iter().copied().fold(0.0, f64::max)
    );
}

/// An export onto a full disk (a 512 KiB tmpfs filled every 32 KiB) is never a 200 with a
/// truncated file: either the complete PNG, or 507 naming the file and "No space", the old
/// export intact and no temporary left. Needs root to mount the tmpfs.
#[cfg(target_os = "linux")]
#[test]
fn exports_on_a_full_disk_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path(), "a.pfm", 300, 200);
    let mnt = dir.path().join("mnt");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=512k", "tmpfs"])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        return skipped("cannot mount a tmpfs (needs root)");
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&mnt);
    let s = start(
        dir.path(),
        &["a.pfm", "--export-dir", mnt.to_str().unwrap()],
    );
    let r = s.export("img=0", "want.png", false);
    assert_eq!(r.status, 200, "{}", r.text());
    let want = std::fs::read(mnt.join("want.png")).unwrap();
    std::fs::remove_file(mnt.join("want.png")).unwrap();
    let old = b"an earlier export".to_vec();
    let (mut ok, mut full) = (0, 0);
    for existing in [false, true] {
        for kib in (0..512).step_by(32).chain([512]) {
            for e in std::fs::read_dir(&mnt).unwrap() {
                std::fs::remove_file(e.unwrap().path()).unwrap();
            }
            let target = mnt.join("out.png");
            if existing {
                std::fs::write(&target, &old).unwrap();
            }
            {
                let mut f = std::fs::File::create(mnt.join("fill")).unwrap();
                for _ in 0..kib {
                    if f.write_all(&[0u8; 1024]).is_err() {
                        break;
                    }
                }
            }
            let r = s.export("img=0", "out.png", true);
            let what = format!("{kib} KiB filled, existing {existing}");
            let names: Vec<String> = std::fs::read_dir(&mnt)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            assert!(
                !names.iter().any(|n| n.ends_with(".hdrtm-tmp")),
                "{what}: {names:?}"
            );
            if r.status == 200 {
                assert!(
                    std::fs::read(&target).unwrap() == want,
                    "{what}: a wrong file"
                );
                ok += 1;
            } else {
                assert_eq!(r.status, 507, "{what}: {}", r.text());
                assert!(
                    r.text().contains("No space") && r.text().contains("out.png"),
                    "{}",
                    r.text()
                );
                if existing {
                    assert_eq!(
                        std::fs::read(&target).unwrap(),
                        old,
                        "{what}: old export lost"
                    );
                } else {
                    assert!(!target.exists(), "{what}: a partial export");
                }
                full += 1;
            }
        }
    }
    assert!(ok > 0 && full > 0, "written {ok}, refused {full}");
}
