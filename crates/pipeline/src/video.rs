//! Video through ffmpeg: probing (ffprobe), decoding to linear RGB in cd/m² ([`Decoder`]),
//! encoding mapped frames ([`Encoder`]) and the two-pass run of a whole video
//! ([`tonemap_video`]).
//!
//! ffmpeg is a separate program, not a library: its processes are driven through
//! `std::process` and pipes (raw frames on stdin and stdout), which costs no new dependency
//! and keeps every codec of the installed ffmpeg. It lives here, not in the CLI, because the
//! Python package runs the same video code.
//!
//! - **Programs.** `ffmpeg` and `ffprobe` from `PATH`, or `$HDRTM_FFMPEG` / `$HDRTM_FFPROBE`.
//! - **Children.** Every ffmpeg process is held in a registry until it has been waited for:
//!   dropping a [`Decoder`] or an [`Encoder`] kills and waits its process, and
//!   [`kill_children`] (for signal handlers) kills and waits them all, so no ffmpeg outlives
//!   the run.
//! - **Output.** An encoder writes to an [`hdrtm_io::atomic::AtomicFile`]'s temporary, which
//!   is renamed onto the output only when ffmpeg has exited with status 0.

use crate::{Error, Result};
use hdrtm_core::operators::Operator;
use hdrtm_core::temporal::TemporalFilter;
use hdrtm_core::{Estimate, ImageView, Mapped, Mapper, Params, SampleKind};
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

mod yuv;

/// The ffmpeg processes not yet waited for, by id.
static CHILDREN: Mutex<Vec<(u64, Child)>> = Mutex::new(Vec::new());
static NEXT_CHILD: AtomicU64 = AtomicU64::new(0);
/// Set by [`kill_children`]: no new process may start.
static STOPPING: AtomicBool = AtomicBool::new(false);

fn children() -> MutexGuard<'static, Vec<(u64, Child)>> {
    CHILDREN.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Whether [`kill_children`] has run: a signal handler is stopping the process (a failure
/// seen after it is the signal's doing).
pub fn stopping() -> bool {
    STOPPING.load(Ordering::SeqCst)
}

/// Kills and waits every ffmpeg process of this process, and refuses to start new ones: for
/// signal handlers, before [`hdrtm_io::atomic::remove_temporaries_and_exit`].
pub fn kill_children() {
    STOPPING.store(true, Ordering::SeqCst);
    let mut reg = children();
    for (_, c) in reg.iter_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    reg.clear();
}

/// Video containers hdrtm writes, by extension.
pub const VIDEO_EXTENSIONS: [&str; 4] = ["mp4", "mkv", "mov", "webm"];

/// Whether `path` names a video container hdrtm writes (`.mp4`, `.mkv`, `.mov`, `.webm`).
pub fn is_video_output(path: &Path) -> bool {
    muxer(path).is_some()
}

/// Whether `path` is read as a video: a container extension (those written, and `.m4v`,
/// `.ts`, `.avi`, `.y4m`).
pub fn is_video_input(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        VIDEO_EXTENSIONS
            .iter()
            .chain(&["m4v", "ts", "m2ts", "avi", "y4m"])
            .any(|v| e.eq_ignore_ascii_case(v))
    })
}

fn muxer(path: &Path) -> Option<&'static str> {
    let e = path.extension()?.to_str()?.to_ascii_lowercase();
    Some(match e.as_str() {
        "mp4" => "mp4",
        "mkv" => "matroska",
        "mov" => "mov",
        "webm" => "webm",
        _ => return None,
    })
}

fn program(var: &str, default: &str) -> PathBuf {
    std::env::var_os(var)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(default))
}

/// The ffmpeg program: `$HDRTM_FFMPEG`, else `ffmpeg` from `PATH`.
pub fn ffmpeg() -> PathBuf {
    program("HDRTM_FFMPEG", "ffmpeg")
}

/// The ffprobe program: `$HDRTM_FFPROBE`, else `ffprobe` from `PATH`.
pub fn ffprobe() -> PathBuf {
    program("HDRTM_FFPROBE", "ffprobe")
}

fn video_error(path: &Path, message: impl Into<String>) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The error for a program that could not be started.
fn spawn_error(prog: &Path, about: &Path, e: &std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        video_error(
            about,
            format!(
                "{} not found: video needs ffmpeg (Debian/Ubuntu: apt-get install ffmpeg), or set {}",
                prog.display(),
                if prog.to_string_lossy().contains("probe") {
                    "HDRTM_FFPROBE"
                } else {
                    "HDRTM_FFMPEG"
                }
            ),
        )
    } else {
        video_error(about, format!("cannot run {}: {e}", prog.display()))
    }
}

/// A started ffmpeg process: registered until waited for, its stderr collected by a thread.
struct Process {
    id: u64,
    prog: PathBuf,
    stderr: Option<JoinHandle<String>>,
    waited: bool,
}

/// The last bytes of ffmpeg's messages kept for an error.
const STDERR_TAIL: usize = 2000;

impl Process {
    /// Starts `cmd` (stdin and stdout as the caller set them, stderr collected), registered.
    fn spawn(
        mut cmd: Command,
        prog: &Path,
        about: &Path,
    ) -> Result<(Self, Option<ChildStdin>, Option<ChildStdout>)> {
        cmd.stderr(Stdio::piped());
        // Registered under the lock: a signal handled in between would otherwise leave a
        // process no one knows to kill.
        let mut reg = children();
        if STOPPING.load(Ordering::SeqCst) {
            return Err(video_error(about, "stopping"));
        }
        let mut child = cmd.spawn().map_err(|e| spawn_error(prog, about, &e))?;
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut all = Vec::new();
                let mut buf = [0u8; 4096];
                while let Ok(n) = s.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    all.extend_from_slice(&buf[..n]);
                    if all.len() > 4 * STDERR_TAIL {
                        all.drain(..all.len() - STDERR_TAIL);
                    }
                }
                let text = String::from_utf8_lossy(&all).into_owned();
                let start = text.len().saturating_sub(STDERR_TAIL);
                let start = (start..text.len())
                    .find(|&i| text.is_char_boundary(i))
                    .unwrap_or(0);
                text[start..].trim().to_string()
            })
        });
        let id = NEXT_CHILD.fetch_add(1, Ordering::Relaxed);
        let stdin = child.stdin.take();
        let stdout = child.stdout.take();
        reg.push((id, child));
        drop(reg);
        Ok((
            Process {
                id,
                prog: prog.to_path_buf(),
                stderr,
                waited: false,
            },
            stdin,
            stdout,
        ))
    }

    /// Waits for the process (polling, so the registry is never held while it runs) and
    /// returns its status and messages.
    fn wait(&mut self) -> (Option<ExitStatus>, String) {
        let status = loop {
            let mut reg = children();
            let Some(pos) = reg.iter().position(|(i, _)| *i == self.id) else {
                // Killed and waited by [`kill_children`].
                break None;
            };
            match reg[pos].1.try_wait() {
                Ok(Some(s)) => {
                    reg.remove(pos);
                    break Some(s);
                }
                Ok(None) => {}
                Err(_) => {
                    let (_, mut c) = reg.remove(pos);
                    let _ = c.kill();
                    break c.wait().ok();
                }
            }
            drop(reg);
            std::thread::sleep(Duration::from_millis(5));
        };
        self.waited = true;
        let text = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        (status, text)
    }

    /// Kills the process (if still running) and waits for it.
    fn kill(&mut self) {
        if let Some((_, c)) = children().iter_mut().find(|(i, _)| *i == self.id) {
            let _ = c.kill();
        }
        self.wait();
    }

    /// `Ok` (with the program's messages) when the process exited with status 0, else an
    /// error naming `about` with the program's last messages.
    fn finish(&mut self, about: &Path, what: &str) -> Result<String> {
        let (status, text) = self.wait();
        match status {
            Some(s) if s.success() => Ok(text),
            s => {
                let how = match s {
                    Some(s) => describe_status(s),
                    None => "was killed".into(),
                };
                let tail = if text.is_empty() {
                    String::new()
                } else {
                    format!(": {}", text.replace('\n', " / "))
                };
                Err(video_error(
                    about,
                    format!("{} {what} {how}{tail}", self.prog.display()),
                ))
            }
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if !self.waited {
            self.kill();
        }
    }
}

fn describe_status(s: ExitStatus) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = s.signal() {
            return format!("was killed by signal {sig}");
        }
    }
    match s.code() {
        Some(c) => format!("failed (exit status {c})"),
        None => "failed".into(),
    }
}

/// The transfer function of an HDR video stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Transfer {
    /// SMPTE ST 2084 (HDR10): code values are absolute luminance up to 10000 cd/m².
    Pq,
    /// ARIB STD-B67 / BT.2100 HLG: relative, scaled to the display's nominal peak.
    Hlg,
}

/// What ffprobe says of a video's first video stream.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct VideoInfo {
    pub width: usize,
    pub height: usize,
    /// Frame rate as a fraction (numerator, denominator).
    pub rate: (u64, u64),
    /// ffprobe's `color_transfer` (`smpte2084`, `arib-std-b67`, `bt709`, …; empty: untagged).
    pub transfer_name: String,
    /// ffprobe's `color_primaries` (empty: untagged).
    pub primaries: String,
    /// ffprobe's `color_space`, the YUV matrix (empty: untagged).
    pub matrix: String,
    /// ffprobe's `color_range` (`tv`, `pc`; empty: untagged).
    pub range: String,
    /// ffprobe's `pix_fmt`, the decoder's own sample layout (`yuv420p10le`, …).
    pub pix_fmt: String,
    /// ffprobe's `chroma_location` (`left`, `topleft`, …; `unspecified`).
    pub chroma_location: String,
    /// Whether the file has an audio stream.
    pub audio: bool,
}

impl VideoInfo {
    /// An untagged PQ stream of `width × height` in `pix_fmt`, for tests.
    #[cfg(test)]
    fn for_test(width: usize, height: usize, pix_fmt: &str) -> Self {
        VideoInfo {
            width,
            height,
            rate: (24, 1),
            transfer_name: "smpte2084".into(),
            primaries: String::new(),
            matrix: String::new(),
            range: String::new(),
            pix_fmt: pix_fmt.into(),
            chroma_location: String::new(),
            audio: false,
        }
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.rate.0 as f64 / self.rate.1.max(1) as f64
    }

    /// How the frames are decoded to linear RGB, for `-v`: a PQ stream in a planar YUV format
    /// of HDR10 as the decoder gives it, converted by hdrtm; anything else through zscale.
    pub fn decoding(&self) -> String {
        match self.converted_here() {
            Some(y) => format!("{} converted by hdrtm (PQ)", y.pix_fmt),
            None => format!("{} through ffmpeg's zscale", self.pix_fmt),
        }
    }

    /// hdrtm's own conversion of this stream's planes: a PQ stream in a format and with tags
    /// [`yuv::Yuv`] takes; `None` for everything zscale converts.
    fn converted_here(&self) -> Option<yuv::Yuv> {
        match self.transfer(Path::new("")) {
            Ok(Transfer::Pq) => yuv::Yuv::new(self),
            _ => None,
        }
    }

    /// The HDR transfer, or an error for SDR and untagged streams.
    pub fn transfer(&self, path: &Path) -> Result<Transfer> {
        match self.transfer_name.as_str() {
            "smpte2084" => Ok(Transfer::Pq),
            "arib-std-b67" => Ok(Transfer::Hlg),
            "" | "unknown" => Err(video_error(
                path,
                "the video stream has no colour transfer tag: hdrtm maps HDR video (PQ or HLG); \
                 tag the transfer (ffmpeg -color_trc smpte2084 or arib-std-b67)",
            )),
            t => Err(video_error(
                path,
                format!(
                    "the video is SDR (transfer {t}): nothing to tone map (hdrtm maps PQ and HLG video)"
                ),
            )),
        }
    }
}

/// Whether an ffprobe colour tag says nothing: empty, `unknown` or `unspecified`.
fn untagged(tag: &str) -> bool {
    tag.is_empty() || tag == "unknown" || tag == "unspecified"
}

/// Largest frame accepted (pixels), as for images: 2¹⁶ on a side.
const MAX_SIDE: usize = 1 << 16;

/// Runs ffprobe on `path`.
pub fn probe(path: &Path) -> Result<VideoInfo> {
    if !path.is_file() {
        return Err(video_error(path, "no such file"));
    }
    let prog = ffprobe();
    let mut cmd = Command::new(&prog);
    cmd.args(["-v", "error", "-show_entries"])
        .arg("stream=codec_type,width,height,pix_fmt,chroma_location,r_frame_rate,avg_frame_rate,color_transfer,color_primaries,color_space,color_range")
        .args(["-of", "json"])
        .arg(path)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let out = cmd.output().map_err(|e| spawn_error(&prog, path, &e))?;
    if !out.status.success() {
        let text = String::from_utf8_lossy(&out.stderr)
            .trim()
            .replace('\n', " / ");
        return Err(video_error(
            path,
            format!("not a video ffmpeg can read: {text}"),
        ));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| video_error(path, format!("ffprobe's answer is not JSON: {e}")))?;
    let streams = v["streams"].as_array().cloned().unwrap_or_default();
    let audio = streams.iter().any(|s| s["codec_type"] == "audio");
    let s = streams
        .iter()
        .find(|s| s["codec_type"] == "video")
        .ok_or_else(|| video_error(path, "no video stream"))?;
    let num = |k: &str| s[k].as_u64().map(|n| n as usize).unwrap_or(0);
    let text = |k: &str| s[k].as_str().unwrap_or("").to_string();
    let (width, height) = (num("width"), num("height"));
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(video_error(
            path,
            format!("unusable frame size {width}×{height}"),
        ));
    }
    let parse_rate = |r: &str| -> Option<(u64, u64)> {
        let (a, b) = r.split_once('/')?;
        let (a, b) = (a.parse().ok()?, b.parse().ok()?);
        (a > 0 && b > 0).then_some((a, b))
    };
    let rate = parse_rate(&text("avg_frame_rate"))
        .or_else(|| parse_rate(&text("r_frame_rate")))
        .ok_or_else(|| video_error(path, "the video stream states no frame rate"))?;
    Ok(VideoInfo {
        width,
        height,
        rate,
        transfer_name: text("color_transfer"),
        primaries: text("color_primaries"),
        matrix: text("color_space"),
        range: text("color_range"),
        pix_fmt: text("pix_fmt"),
        chroma_location: text("chroma_location"),
        audio,
    })
}

/// How ffmpeg hands a frame over, and how it becomes linear BT.709 RGB in cd/m².
#[derive(Debug, Clone)]
enum Wire {
    /// zscale's linear float RGB (planes G, B, R), `scale` cd/m² per unit.
    Float {
        width: usize,
        height: usize,
        scale: f32,
    },
    /// A PQ stream's own planar YUV, as decoded, converted here ([`yuv`]).
    Yuv(yuv::Yuv),
}

impl Wire {
    /// Width and height of a frame.
    fn size(&self) -> (usize, usize) {
        match self {
            Wire::Float { width, height, .. } => (*width, *height),
            Wire::Yuv(y) => y.size(),
        }
    }

    /// Bytes of one frame.
    fn frame_bytes(&self) -> usize {
        match self {
            Wire::Float { width, height, .. } => width * height * 12,
            Wire::Yuv(y) => y.frame_bytes(),
        }
    }

    /// Row `y` of the frame in `raw` into `out` (`width × 3` interleaved RGB), compiled for
    /// the CPU's vector extensions where it has them ([`hdrtm_core::with_simd`]).
    fn row(&self, raw: &[u8], y: usize, out: &mut [f32], scratch: &mut Vec<f32>) {
        hdrtm_core::with_simd(RowWork {
            wire: self,
            raw,
            y,
            out,
            scratch,
        })
    }

    /// [`Wire::row`] in whichever build `with_simd` picks.
    #[inline(always)]
    fn row_here(&self, raw: &[u8], y: usize, out: &mut [f32], scratch: &mut Vec<f32>) {
        match self {
            Wire::Float {
                width,
                height,
                scale,
            } => {
                let n = width * height * 4;
                let plane = |p: usize| {
                    raw[p * n + y * width * 4..p * n + (y + 1) * width * 4].chunks_exact(4)
                };
                let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) * scale;
                for (((px, g), b), r) in out
                    .chunks_exact_mut(3)
                    .zip(plane(0))
                    .zip(plane(1))
                    .zip(plane(2))
                {
                    px[0] = f(r);
                    px[1] = f(g);
                    px[2] = f(b);
                }
            }
            Wire::Yuv(yuv) => yuv.row(raw, y, out, scratch),
        }
    }

    /// The whole frame in `raw` into `rgb`, rows in parallel.
    fn frame(&self, raw: &[u8], rgb: &mut [f32]) {
        use rayon::prelude::*;
        rgb.par_chunks_mut(self.size().0 * 3)
            .enumerate()
            .for_each_init(Vec::new, |scratch, (y, row)| self.row(raw, y, row, scratch));
    }
}

/// One row's conversion, as work for [`hdrtm_core::with_simd`].
struct RowWork<'a> {
    wire: &'a Wire,
    raw: &'a [u8],
    y: usize,
    out: &'a mut [f32],
    scratch: &'a mut Vec<f32>,
}

impl hdrtm_core::SimdWork for RowWork<'_> {
    type Output = ();
    #[inline(always)]
    fn run(self) {
        self.wire.row_here(self.raw, self.y, self.out, self.scratch);
    }
}

/// Decodes a video's frames to linear BT.709 RGB in cd/m²: a PQ stream in one of the
/// planar YUV formats of HDR10 (10 or 12 bits, 4:2:0, 4:2:2 or 4:4:4) comes over as decoded
/// and is converted here (ST 2084's EOTF exactly); anything else goes through ffmpeg's zscale
/// (HLG scaled to its nominal peak).
pub struct Decoder {
    proc: Process,
    out: BufReader<ChildStdout>,
    path: PathBuf,
    wire: Wire,
    raw: Vec<u8>,
    frames: u64,
}

/// zscale's nominal peak for PQ: its linear output is cd/m² / `npl`.
const PQ_NPL: f64 = 10000.0;
/// zscale's npl for HLG: its linear 1.0 is then HLG's peak.
const HLG_NPL: f64 = 1000.0;

impl Decoder {
    /// Starts decoding `path` (probed as `info`); HLG is scaled to `hlg_peak` cd/m².
    pub fn open(path: &Path, info: &VideoInfo, hlg_peak: f64) -> Result<Self> {
        Self::open_with(path, info, hlg_peak, false)
    }

    /// As [`Decoder::open`]; `zscale` sends every stream through zscale (to compare).
    pub(crate) fn open_with(
        path: &Path,
        info: &VideoInfo,
        hlg_peak: f64,
        zscale: bool,
    ) -> Result<Self> {
        let transfer = info.transfer(path)?;
        let yuv = if zscale { None } else { info.converted_here() };
        let prog = ffmpeg();
        let mut cmd = Command::new(&prog);
        cmd.args(["-nostdin", "-hide_banner", "-v", "error", "-i"])
            .arg(path)
            // Every decoded frame once, as it comes (no frame rate conversion).
            .args(["-map", "0:v:0", "-an", "-sn", "-vsync", "passthrough"]);
        let wire = if let Some(yuv) = yuv {
            cmd.args(["-f", "rawvideo", "-pix_fmt", yuv.pix_fmt]);
            Wire::Yuv(yuv)
        } else {
            // zscale's HLG is BT.2100's reference display (OOTF gamma 1.2, peak 1000 cd/m²)
            // whatever its npl: 1000 cd/m² out is the nominal peak, scaled to `hlg_peak`.
            let (tin, npl, scale) = match transfer {
                Transfer::Pq => ("smpte2084", PQ_NPL, PQ_NPL),
                Transfer::Hlg => ("arib-std-b67", HLG_NPL, hlg_peak),
            };
            // Untagged primaries, matrix and range: what HDR video is made with.
            let mut zs = format!("zscale=tin={tin}:t=linear:npl={npl}:p=bt709");
            if untagged(&info.primaries) {
                zs.push_str(":pin=2020");
            }
            if untagged(&info.matrix) {
                zs.push_str(":min=2020_ncl");
            }
            if untagged(&info.range) {
                zs.push_str(":rin=limited");
            }
            cmd.arg("-vf").arg(format!("{zs},format=gbrpf32le")).args([
                "-f",
                "rawvideo",
                "-pix_fmt",
                "gbrpf32le",
            ]);
            Wire::Float {
                width: info.width,
                height: info.height,
                scale: scale as f32,
            }
        };
        cmd.arg("pipe:1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped());
        let (proc, _, out) = Process::spawn(cmd, &prog, path)?;
        let out = out.ok_or_else(|| video_error(path, "ffmpeg gave no output pipe"))?;
        Ok(Decoder {
            proc,
            out: BufReader::with_capacity(1 << 20, out),
            path: path.to_path_buf(),
            raw: Vec::new(),
            wire,
            frames: 0,
        })
    }

    /// How the frames come over and are converted.
    fn wire(&self) -> &Wire {
        &self.wire
    }

    /// Reads the next frame into `rgb` (`width × height × 3`, interleaved): `Ok(false)` after
    /// the last one. A frame cut short, or ffmpeg failing, is an error naming the file and
    /// the frame.
    pub fn read_frame(&mut self, rgb: &mut [f32]) -> Result<bool> {
        let mut raw = std::mem::take(&mut self.raw);
        raw.resize(self.wire.frame_bytes(), 0);
        let got = self.read_raw(&mut raw);
        if let Ok(true) = got {
            let (w, h) = self.wire.size();
            assert_eq!(rgb.len(), w * h * 3, "a frame of {w}×{h} RGB pixels");
            self.wire.frame(&raw, rgb);
        }
        self.raw = raw;
        got
    }

    /// Reads the next frame as it comes over ([`Wire::frame_bytes`] bytes): `Ok(false)`
    /// after the last one.
    fn read_raw(&mut self, raw: &mut [u8]) -> Result<bool> {
        assert_eq!(raw.len(), self.wire.frame_bytes(), "one frame's bytes");
        let mut got = 0;
        while got < raw.len() {
            match self.out.read(&mut raw[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(video_error(
                        &self.path,
                        format!("reading frame {} from ffmpeg: {e}", self.frames),
                    ))
                }
            }
        }
        if got < raw.len() {
            // The end, cleanly or not: ffmpeg's status decides.
            let frame = self.frames;
            let messages = self
                .proc
                .finish(&self.path, &format!("decoding frame {frame}"))?;
            // ffmpeg ends a truncated or damaged file with status 0 after what it could
            // decode; at `-v error` it says nothing about a sound one.
            if !messages.is_empty() {
                return Err(video_error(
                    &self.path,
                    format!(
                        "corrupt or truncated video (ffmpeg stopped after {frame} frames): {}",
                        messages.replace('\n', " / ")
                    ),
                ));
            }
            if got > 0 {
                return Err(video_error(
                    &self.path,
                    format!("frame {frame} is cut short ({got} of {} bytes)", raw.len()),
                ));
            }
            if frame == 0 {
                return Err(video_error(&self.path, "the video has no frames"));
            }
            return Ok(false);
        }
        self.frames += 1;
        Ok(true)
    }

    /// Frames read so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

/// Video codecs, each through the encoder Debian's ffmpeg has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Codec {
    /// H.264 (libx264), 8-bit 4:2:0.
    H264,
    /// HEVC (libx265), 10-bit 4:2:0.
    Hevc,
    /// Apple ProRes 422 HQ (prores_ks), 10-bit 4:2:2.
    Prores,
    /// AV1 (libsvtav1, else libaom-av1), 10-bit 4:2:0.
    Av1,
}

impl Codec {
    /// `h264`, `hevc`, `prores`, `av1`.
    pub fn from_name(s: &str) -> Option<Self> {
        Some(match s.to_ascii_lowercase().as_str() {
            "h264" | "avc" => Codec::H264,
            "hevc" | "h265" => Codec::Hevc,
            "prores" => Codec::Prores,
            "av1" => Codec::Av1,
            _ => return None,
        })
    }

    /// The name [`Codec::from_name`] takes.
    pub fn name(self) -> &'static str {
        match self {
            Codec::H264 => "h264",
            Codec::Hevc => "hevc",
            Codec::Prores => "prores",
            Codec::Av1 => "av1",
        }
    }

    /// The ffmpeg encoders that make it, in order of preference.
    fn encoders(self) -> &'static [&'static str] {
        match self {
            Codec::H264 => &["libx264"],
            Codec::Hevc => &["libx265"],
            Codec::Prores => &["prores_ks"],
            Codec::Av1 => &["libsvtav1", "libaom-av1"],
        }
    }

    /// The samples it is fed: 8-bit for H.264, 16-bit (encoded as 10-bit) for the others.
    pub fn sample_kind(self) -> SampleKind {
        match self {
            Codec::H264 => SampleKind::U8,
            _ => SampleKind::U16,
        }
    }

    /// The default `--crf` (none for ProRes, which takes none).
    pub fn default_crf(self) -> Option<u32> {
        match self {
            Codec::H264 => Some(18),
            Codec::Hevc => Some(20),
            Codec::Av1 => Some(30),
            Codec::Prores => None,
        }
    }
}

/// The speed presets of x264 and x265, fastest first.
pub const X264_PRESETS: [&str; 10] = [
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
    "placebo",
];

/// How to encode a video.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct EncodeOptions {
    /// `None`: AV1 for `.webm`, else H.264.
    pub codec: Option<Codec>,
    /// Constant rate factor (`None`: the codec's default).
    pub crf: Option<u32>,
    /// x264/x265 speed preset (`ultrafast` … `veryslow`; `None`: the encoder's `medium`).
    pub preset: Option<String>,
    /// Frame rate (numerator, denominator).
    pub rate: (u64, u64),
    /// A file whose audio streams are copied into the output.
    pub audio_from: Option<PathBuf>,
}

impl EncodeOptions {
    /// H.264 (AV1 for `.webm`) at `rate`, default quality, no audio.
    pub fn new(rate: (u64, u64)) -> Self {
        EncodeOptions {
            codec: None,
            crf: None,
            preset: None,
            rate,
            audio_from: None,
        }
    }
}

/// A frame rate as a fraction: whole rates exactly, others to a millionth.
pub fn rate_of(fps: f64) -> (u64, u64) {
    if fps.fract() == 0.0 {
        (fps as u64, 1)
    } else {
        ((fps * 1e6).round() as u64, 1_000_000)
    }
}

/// The encoders of the installed ffmpeg, asked once.
fn encoders(about: &Path) -> Result<String> {
    static LIST: Mutex<Option<String>> = Mutex::new(None);
    let mut list = LIST.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(l) = list.as_ref() {
        return Ok(l.clone());
    }
    let prog = ffmpeg();
    let out = Command::new(&prog)
        .args(["-hide_banner", "-nostdin", "-encoders"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map_err(|e| spawn_error(&prog, about, &e))?;
    if !out.status.success() {
        return Err(video_error(
            about,
            format!(
                "{} -encoders {}",
                prog.display(),
                describe_status(out.status)
            ),
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    *list = Some(text.clone());
    Ok(text)
}

/// The encoder list asked for on another thread, so that ffmpeg's start-up (about a tenth of a
/// second) overlaps the probe and the first pass instead of coming between the passes. Joined
/// when dropped: no ffmpeg outlives the run, and an early error (a failed probe) is reported
/// once `ffmpeg -encoders` has exited. A failure is not kept: [`Encoder::create`] asks again
/// and reports it for its output.
#[must_use = "dropped at once, it waits for the look-up"]
pub struct EncoderLookUp(Option<JoinHandle<()>>);

impl Drop for EncoderLookUp {
    fn drop(&mut self) {
        if let Some(t) = self.0.take() {
            let _ = t.join();
        }
    }
}

/// Starts the look-up of the installed ffmpeg's encoders (see [`EncoderLookUp`]).
/// Where no thread can be started, nothing is: [`Encoder::create`] asks in its turn.
pub fn look_up_encoders() -> EncoderLookUp {
    let ask = || {
        let _ = encoders(Path::new("ffmpeg"));
    };
    EncoderLookUp(std::thread::Builder::new().spawn(ask).ok())
}

/// Pipes mapped frames (rawvideo RGB) to an ffmpeg that encodes them into a temporary file,
/// renamed onto the output by [`Encoder::finish`] once ffmpeg has exited cleanly.
pub struct Encoder {
    proc: Process,
    stdin: Option<ChildStdin>,
    file: Option<hdrtm_io::atomic::AtomicFile>,
    target: PathBuf,
    codec: Codec,
    frame_len: usize,
    frames: u64,
    bytes: Vec<u8>,
}

impl Encoder {
    /// Starts ffmpeg encoding `width × height` frames into `target` (`.mp4`, `.mkv`, `.mov`,
    /// `.webm`). Fails, naming the output, for an unknown container, a codec the container
    /// or the installed ffmpeg lacks, or an odd size the codec's chroma cannot take.
    pub fn create(
        target: &Path,
        width: usize,
        height: usize,
        opts: &EncodeOptions,
    ) -> Result<Self> {
        let mux = muxer(target).ok_or_else(|| {
            Error::usage(
                target,
                "not a video file name (use .mp4, .mkv, .mov or .webm)",
            )
        })?;
        let codec = opts.codec.unwrap_or(if mux == "webm" {
            Codec::Av1
        } else {
            Codec::H264
        });
        if mux == "webm" && codec != Codec::Av1 {
            return Err(Error::usage(
                target,
                format!(
                    "WebM holds AV1 here, not {}: use --codec av1 or another container",
                    codec.name()
                ),
            ));
        }
        if codec == Codec::Prores && mux != "mov" && mux != "matroska" {
            return Err(Error::usage(target, "ProRes goes into .mov or .mkv"));
        }
        if let Some(p) = &opts.preset {
            if !matches!(codec, Codec::H264 | Codec::Hevc) {
                return Err(Error::usage(
                    target,
                    format!("--preset is for h264 and hevc, not {}", codec.name()),
                ));
            }
            if !X264_PRESETS.contains(&p.as_str()) {
                return Err(Error::usage(
                    target,
                    format!("unknown --preset {p} (one of {})", X264_PRESETS.join(", ")),
                ));
            }
        }
        if codec == Codec::Prores && opts.crf.is_some() {
            return Err(Error::usage(
                target,
                "ProRes takes no --crf (it is a fixed-quality intermediate codec)",
            ));
        }
        let (chroma_w, chroma_h) = if codec == Codec::Prores {
            (2, 1)
        } else {
            (2, 2)
        };
        if !width.is_multiple_of(chroma_w)
            || !height.is_multiple_of(chroma_h)
            || width == 0
            || height == 0
        {
            return Err(Error::usage(
                target,
                format!(
                    "{width}×{height}: {} with {} chroma needs an even {}",
                    codec.name(),
                    if chroma_h == 2 { "4:2:0" } else { "4:2:2" },
                    if chroma_h == 2 {
                        "width and height"
                    } else {
                        "width"
                    }
                ),
            ));
        }
        let list = encoders(target)?;
        let has = |name: &str| {
            list.lines()
                .any(|l| l.split_whitespace().nth(1) == Some(name))
        };
        let encoder = codec
            .encoders()
            .iter()
            .copied()
            .find(|e| has(e))
            .ok_or_else(|| {
                video_error(
                    target,
                    format!(
                        "the installed {} has no {} encoder ({}): choose another --codec",
                        ffmpeg().display(),
                        codec.name(),
                        codec.encoders().join(" or ")
                    ),
                )
            })?;
        let file = hdrtm_io::atomic::AtomicFile::create(target)?;
        let tmp = file
            .temp_path()
            .ok_or_else(|| Error::usage(target, "video cannot be written to standard output"))?
            .to_path_buf();
        let (in_fmt, out_fmt) = match codec {
            Codec::H264 => ("rgb24", "yuv420p"),
            Codec::Prores => ("rgb48le", "yuv422p10le"),
            Codec::Hevc | Codec::Av1 => ("rgb48le", "yuv420p10le"),
        };
        let prog = ffmpeg();
        let mut cmd = Command::new(&prog);
        cmd.args(["-hide_banner", "-nostats", "-v", "error"])
            .args(["-f", "rawvideo", "-pix_fmt", in_fmt, "-s"])
            .arg(format!("{width}x{height}"))
            .arg("-framerate")
            .arg(format!("{}/{}", opts.rate.0, opts.rate.1))
            .args(["-i", "pipe:0"]);
        if let Some(a) = &opts.audio_from {
            cmd.arg("-i").arg(a);
            cmd.args(["-map", "0:v:0", "-map", "1:a?", "-c:a", "copy"]);
        }
        // RGB to BT.709 limited-range YUV (swscale's default matrix would be BT.601), and
        // the tags on the frames too (prores_ks takes them from there, not the options).
        cmd.arg("-vf").arg(format!(
            "scale=out_color_matrix=bt709:out_range=tv:flags=accurate_rnd+full_chroma_int,format={out_fmt},\
             setparams=color_primaries=bt709:color_trc=bt709:colorspace=bt709:range=tv"
        ));
        cmd.args(["-c:v", encoder]);
        if let Some(crf) = opts.crf.or(codec.default_crf()) {
            cmd.arg("-crf").arg(crf.to_string());
        }
        if let Some(p) = &opts.preset {
            cmd.args(["-preset", p]);
        }
        match encoder {
            "libx265" => {
                cmd.args(["-x265-params", "log-level=error"]);
                if mux == "mp4" || mux == "mov" {
                    cmd.args(["-tag:v", "hvc1"]);
                }
            }
            "libaom-av1" => {
                cmd.args(["-b:v", "0", "-cpu-used", "6", "-row-mt", "1"]);
            }
            "libsvtav1" => {
                cmd.args(["-preset", "8"]);
            }
            "prores_ks" => {
                cmd.args(["-profile:v", "3"]);
            }
            _ => {}
        }
        if mux == "mp4" || mux == "mov" {
            // The colour tags as a `colr` box (ProRes in .mov has none otherwise).
            cmd.args(["-movflags", "+write_colr"]);
        }
        cmd.args([
            "-color_primaries",
            "bt709",
            "-color_trc",
            "bt709",
            "-colorspace",
            "bt709",
            "-color_range",
            "tv",
            "-f",
            mux,
            "-y",
        ])
        .arg(&tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null());
        let (proc, stdin, _) = Process::spawn(cmd, &prog, target)?;
        let stdin = stdin.ok_or_else(|| video_error(target, "ffmpeg gave no input pipe"))?;
        Ok(Encoder {
            proc,
            stdin: Some(stdin),
            file: Some(file),
            target: target.to_path_buf(),
            codec,
            frame_len: width * height * 3,
            frames: 0,
            bytes: Vec::new(),
        })
    }

    /// The sample type [`Encoder::write_frame`] takes.
    pub fn sample_kind(&self) -> SampleKind {
        self.codec.sample_kind()
    }

    /// The codec chosen.
    pub fn codec(&self) -> Codec {
        self.codec
    }

    /// Sends one mapped frame (`width × height × 3` samples of [`Encoder::sample_kind`]).
    pub fn write_frame(&mut self, frame: &Mapped) -> Result<()> {
        if frame.len() != self.frame_len || frame.kind() != self.sample_kind() {
            return Err(Error::usage(
                &self.target,
                format!(
                    "a frame of {} samples, {} expected",
                    frame.len(),
                    self.frame_len
                ),
            ));
        }
        // 8-bit samples are the bytes ffmpeg reads: sent as they are, without a copy.
        let bytes: &[u8] = match frame {
            Mapped::U8(v) => v,
            Mapped::U16(v) => {
                self.bytes.clear();
                self.bytes.extend(v.iter().flat_map(|s| s.to_le_bytes()));
                &self.bytes
            }
            Mapped::F32(_) => unreachable!("checked above"),
        };
        let frame_no = self.frames;
        let sent = match self.stdin.as_mut() {
            Some(s) => s.write_all(bytes),
            None => Err(std::io::Error::other("the encoder is closed")),
        };
        if let Err(e) = sent {
            // ffmpeg stopped reading: its own status and messages say why.
            self.stdin = None;
            self.proc
                .finish(&self.target, &format!("encoding frame {frame_no}"))?;
            return Err(video_error(
                &self.target,
                format!("sending frame {frame_no} to ffmpeg: {e}"),
            ));
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes ffmpeg's input, waits for it and, when it exited with status 0, renames the
    /// temporary onto the output. Returns the frames written.
    pub fn finish(mut self) -> Result<u64> {
        // Closing the pipe is ffmpeg's end of input.
        self.stdin = None;
        let frames = self.frames;
        self.proc.finish(&self.target, "encoding")?;
        if frames == 0 {
            return Err(video_error(&self.target, "no frames to write"));
        }
        let file = self
            .file
            .take()
            .ok_or_else(|| Error::usage(&self.target, "already finished"))?;
        file.commit()?;
        Ok(frames)
    }
}

impl Drop for Encoder {
    fn drop(&mut self) {
        // Unfinished: ffmpeg is killed and waited (Process's drop) before the temporary is
        // removed (the AtomicFile's drop), so nothing writes it again.
        self.stdin = None;
        self.proc.kill();
    }
}

/// How to map a video's frames.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct VideoMapping {
    pub params: Params,
    pub operator: hdrtm_core::operators::Operator,
    pub op_params: hdrtm_core::operators::OperatorParams,
    /// HLG's nominal peak in cd/m².
    pub hlg_peak: f64,
    /// Decode limits: the frame size is checked against them before anything is allocated.
    pub limits: hdrtm_io::Limits,
}

impl VideoMapping {
    /// The default operator and parameters, HLG at 1000 cd/m².
    pub fn new(params: Params) -> Self {
        VideoMapping {
            params,
            operator: hdrtm_core::operators::Operator::Barladian2005,
            op_params: Default::default(),
            hlg_peak: DEFAULT_HLG_PEAK,
            limits: hdrtm_io::Limits::default(),
        }
    }
}

/// HLG's nominal peak luminance by default (BT.2100's reference display), cd/m².
pub const DEFAULT_HLG_PEAK: f64 = 1000.0;

/// The luminance scale of decoded video: its values are cd/m² already.
const VIDEO_SCALE: Option<f64> = Some(1.0);

/// Frames decoded ahead of the stage that uses them.
const AHEAD: usize = 2;

/// One decoded frame: as it came over, and converted to RGB unless only rows are wanted.
#[derive(Clone)]
struct Frame {
    raw: Vec<u8>,
    rgb: Vec<f32>,
}

/// Runs `each` on every decoded frame of `path` in order, decoding (and, when `rgb`,
/// converting the whole frame) on another thread: the decoder's process, that thread and this
/// one overlap. Returns the frames read.
fn for_each_frame(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    rgb: bool,
    each: &mut dyn FnMut(u64, &Wire, &Frame) -> Result<()>,
) -> Result<u64> {
    let (w, h) = (info.width as u64, info.height as u64);
    m.limits.check_dimensions(path, w, h)?;
    // A frame in flight is its raw copy and up to three interleaved ones, 12 bytes a pixel.
    m.limits
        .check_alloc(path, w * h * 12 * (AHEAD as u64 + 2))?;
    let mut decoder = Decoder::open(path, info, m.hlg_peak)?;
    let wire = decoder.wire().clone();
    let len = if rgb { info.width * info.height * 3 } else { 0 };
    let bytes = wire.frame_bytes();
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Frame>>(AHEAD);
        let (free_tx, free_rx) = std::sync::mpsc::channel::<Frame>();
        let reader = scope.spawn(move || {
            loop {
                let mut f = free_rx.try_recv().unwrap_or_else(|_| Frame {
                    raw: vec![0; bytes],
                    rgb: vec![0.0; len],
                });
                match decoder.read_raw(&mut f.raw) {
                    Ok(true) => {
                        if rgb {
                            decoder.wire().frame(&f.raw, &mut f.rgb);
                        }
                        if tx.send(Ok(f)).is_err() {
                            break;
                        }
                    }
                    Ok(false) => break,
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        break;
                    }
                }
            }
            // Dropped here: a decoder stopped early is killed and waited.
            drop(decoder);
        });
        let mut n = 0;
        let mut result = Ok(());
        for frame in rx.iter() {
            let step = frame.and_then(|f| {
                let r = each(n, &wire, &f);
                let _ = free_tx.send(f);
                r
            });
            if let Err(e) = step {
                result = Err(e);
                break;
            }
            n += 1;
        }
        drop(rx);
        let _ = reader.join();
        result.map(|()| n)
    })
}

/// Pass 1: every frame's own estimate of the default operator, from the rows the sparse grid
/// samples as for an image (only those rows are converted to RGB). `progress` gets the
/// frames done.
pub fn estimate_video(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    progress: &dyn Fn(u64),
) -> Result<Vec<Estimate>> {
    let mut out = Vec::new();
    let mut rows = SampledRows::new(info);
    for_each_frame(path, info, m, false, &mut |i, wire, frame| {
        out.push(rows.estimate(path, info, m, Decoded::new(i, wire, frame))?);
        progress(i + 1);
        Ok(())
    })?;
    Ok(out)
}

/// Frame `i` as the decoder handed it over: its bytes, how they are laid out, and its
/// linear RGB where the whole frame was converted (else empty).
#[derive(Clone, Copy)]
struct Decoded<'a> {
    i: u64,
    wire: &'a Wire,
    raw: &'a [u8],
    rgb: &'a [f32],
}

impl<'a> Decoded<'a> {
    fn new(i: u64, wire: &'a Wire, frame: &'a Frame) -> Self {
        Decoded {
            i,
            wire,
            raw: &frame.raw,
            rgb: &frame.rgb,
        }
    }
}

/// The buffers of [`SampledRows::estimate`], reused from frame to frame.
struct SampledRows {
    row: Vec<f32>,
    scratch: Vec<f32>,
}

impl SampledRows {
    fn new(info: &VideoInfo) -> Self {
        SampledRows {
            row: vec![0f32; info.width * 3],
            scratch: Vec::new(),
        }
    }

    /// Frame `f`'s own estimate from the rows the sparse grid samples: taken from its
    /// converted RGB where the whole frame was converted, else converted from the decoder's
    /// bytes alone. What [`hdrtm_core::estimate`] gives for the whole converted frame.
    fn estimate(
        &mut self,
        path: &Path,
        info: &VideoInfo,
        m: &VideoMapping,
        f: Decoded,
    ) -> Result<Estimate> {
        let Decoded { i, wire, raw, rgb } = f;
        let fail = |e: hdrtm_core::CoreError| video_error(path, format!("frame {i}: {e}"));
        let mut sampler = hdrtm_core::Sampler::new(info.width, info.height, &m.params, VIDEO_SCALE)
            .map_err(fail)?;
        let row_len = info.width * 3;
        for y in 0..info.height {
            if sampler.wants_row(y) {
                let row = if rgb.is_empty() {
                    wire.row(raw, y, &mut self.row, &mut self.scratch);
                    &self.row[..]
                } else {
                    &rgb[y * row_len..(y + 1) * row_len]
                };
                sampler.push_row(y, row, 3).map_err(fail)?;
            }
        }
        Ok(sampler.finish())
    }
}

/// Pass 2: decodes `path` again and maps frame `i` with `estimates[i]` into `kind` samples,
/// handing each to `sink` in order (on another thread, so encoding overlaps mapping). A
/// frame count that differs from pass 1's is an error.
pub fn map_video(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    estimates: &[Estimate],
    kind: SampleKind,
    sink: &mut (dyn FnMut(u64, Mapped) -> Result<()> + Send),
    progress: &dyn Fn(u64),
) -> Result<u64> {
    let n = with_sink(sink, &mut |send| {
        for_each_frame(path, info, m, !fuses(m), &mut |i, wire, frame| {
            let est = estimates.get(i as usize).ok_or_else(|| {
                video_error(
                    path,
                    format!(
                        "the video changed: more than the {} frames of pass 1",
                        estimates.len()
                    ),
                )
            })?;
            send(
                i,
                map_decoded(path, info, m, Decoded::new(i, wire, frame), est, kind)?,
            )?;
            progress(i + 1);
            Ok(())
        })
    })?;
    if n as usize != estimates.len() {
        return Err(video_error(
            path,
            format!(
                "the video changed: {n} frames now, {} in pass 1",
                estimates.len()
            ),
        ));
    }
    Ok(n)
}

/// Hands frame `i`, mapped, to the sink's thread.
type SendFrame<'a> = dyn Fn(u64, Mapped) -> Result<()> + 'a;

/// Runs `body` with a `send` that hands mapped frames to `sink` on another thread, in order
/// (so that encoding overlaps mapping); a failed sink stops `body`'s sends, and its error is
/// the one returned.
fn with_sink<R: Send>(
    sink: &mut (dyn FnMut(u64, Mapped) -> Result<()> + Send),
    body: &mut dyn FnMut(&SendFrame<'_>) -> Result<R>,
) -> Result<R> {
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, Mapped)>(AHEAD);
        let writer = scope.spawn(move || -> Result<()> {
            for (i, frame) in rx {
                sink(i, frame)?;
            }
            Ok(())
        });
        let send = |i: u64, out: Mapped| {
            tx.send((i, out))
                .map_err(|_| Error::usage(Path::new("<video sink>"), "stopped"))
        };
        let result = body(&send);
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        written?;
        result
    })
}

/// Whether frames are mapped straight from the decoder's bytes ([`map_decoded`]): the
/// default operator's, which maps a row at a time.
fn fuses(m: &VideoMapping) -> bool {
    m.operator == Operator::Barladian2005
}

/// Rows converted and mapped together by one task of [`map_decoded`].
const FUSED_ROWS: usize = 4;

/// A decoded frame mapped with `est` into `kind` samples. With the default operator
/// ([`fuses`]) from its bytes (`f.rgb` is then empty), each few rows converted and mapped at
/// once on every core, so that no frame of linear `f32` RGB (24 MB at 1920 × 1080) is written
/// out and read back: the bytes of [`map_frame`] on the converted frame (tested). Else from
/// its converted RGB.
fn map_decoded(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    f: Decoded,
    est: &Estimate,
    kind: SampleKind,
) -> Result<Mapped> {
    if !fuses(m) {
        return map_frame(path, info, m, f.i, f.rgb, est, kind);
    }
    use rayon::prelude::*;
    let Decoded { i, wire, raw, .. } = f;
    let fail = |e: hdrtm_core::CoreError| video_error(path, format!("frame {i}: {e}"));
    let mapper = Mapper::new(est, &m.params).map_err(fail)?;
    let row_len = info.width * 3;
    let mut data = Mapped::zeroed(kind, row_len * info.height);
    data.par_chunks_mut(row_len * info.height, row_len * FUSED_ROWS)
        .enumerate()
        .try_for_each_init(
            || (vec![0f32; row_len], Vec::new()),
            |(rgb, scratch), (k, mut rows)| {
                for j in 0..rows.len() / row_len {
                    wire.row(raw, k * FUSED_ROWS + j, rgb, scratch);
                    let dst = rows.slice_mut(j * row_len..(j + 1) * row_len);
                    mapper.map_row(rgb, 3, dst, 3)?;
                }
                Ok(())
            },
        )
        .map_err(fail)?;
    Ok(data)
}

/// Frame `i` (`rgb`, linear cd/m²) mapped with `est` into `kind` samples.
fn map_frame(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    i: u64,
    rgb: &[f32],
    est: &Estimate,
    kind: SampleKind,
) -> Result<Mapped> {
    let view = ImageView::new(rgb, info.width, info.height, 3).map_err(|e| Error::core(path, e))?;
    let mut mapping = crate::Mapping::new(m.operator, &m.params, &m.op_params);
    mapping.estimate = Some(est);
    mapping.file_scale = VIDEO_SCALE;
    mapping.kind = kind;
    let out = crate::map_image(&view, &mapping)
        .map_err(|e| video_error(path, format!("frame {i}: {e}")))?;
    Ok(out.data)
}

/// The two passes in one, for a causal filter ([`TemporalFilter::is_causal`]: `--filter
/// causal`, or none): each frame is decoded once, estimated from its sampled rows as in pass
/// 1, filtered from the frames before it ([`hdrtm_core::temporal::CausalFilter`]), mapped
/// and handed to `sink` in order (on another thread). The first frame waits for the second,
/// so that a video of one frame keeps its own estimate as [`TemporalFilter::apply`] leaves
/// it: the frames are then those of [`estimate_video`], the filter and [`map_video`]. Returns
/// the frames' own estimates and the filtered ones.
pub fn map_video_causal(
    path: &Path,
    info: &VideoInfo,
    m: &VideoMapping,
    filter: &TemporalFilter,
    kind: SampleKind,
    sink: &mut (dyn FnMut(u64, Mapped) -> Result<()> + Send),
    progress: &dyn Fn(u64),
) -> Result<(Vec<Estimate>, Vec<Estimate>)> {
    let mut causal = filter
        .causal(&m.params)
        .ok_or_else(|| Error::usage(path, "one pass needs a causal filter"))?;
    let (mut own, mut filtered) = (Vec::new(), Vec::new());
    let mut rows = SampledRows::new(info);
    with_sink(sink, &mut |send| {
        let mut first: Option<(Wire, Frame)> = None;
        for_each_frame(path, info, m, !fuses(m), &mut |i, wire, frame| {
            own.push(rows.estimate(path, info, m, Decoded::new(i, wire, frame))?);
            if i == 0 {
                first = Some((wire.clone(), frame.clone()));
                return Ok(());
            }
            if let Some((_, frame0)) = first.take() {
                let f0 = causal.push(&own[0]);
                send(
                    0,
                    map_decoded(path, info, m, Decoded::new(0, wire, &frame0), &f0, kind)?,
                )?;
                filtered.push(f0);
                progress(1);
            }
            let f = causal.push(&own[i as usize]);
            send(
                i,
                map_decoded(path, info, m, Decoded::new(i, wire, frame), &f, kind)?,
            )?;
            filtered.push(f);
            progress(i + 1);
            Ok(())
        })?;
        if let Some((wire, frame0)) = first.take() {
            // One frame: its own estimate.
            send(
                0,
                map_decoded(
                    path,
                    info,
                    m,
                    Decoded::new(0, &wire, &frame0),
                    &own[0],
                    kind,
                )?,
            )?;
            filtered.push(own[0].clone());
            progress(1);
        }
        Ok(())
    })?;
    Ok((own, filtered))
}

/// A whole video to a video: probe, pass 1, the temporal filter (at the video's own frame
/// rate), pass 2 into an [`Encoder`] (audio copied when `audio`); one pass for a causal
/// filter ([`map_video_causal`]). Returns the estimates the frames were mapped with.
pub fn tonemap_video(
    input: &Path,
    output: &Path,
    m: &VideoMapping,
    filter: &TemporalFilter,
    codec: Option<Codec>,
    crf: Option<u32>,
    audio: bool,
) -> Result<Vec<Estimate>> {
    let _encoders = look_up_encoders();
    let info = probe(input)?;
    info.transfer(input)?;
    let mut filter = *filter;
    filter.fps = info.fps();
    let mut opts = EncodeOptions::new(info.rate);
    opts.codec = codec;
    opts.crf = crf;
    opts.audio_from = (audio && info.audio).then(|| input.to_path_buf());
    // Two passes unless causal: every frame's own estimate first, then the filter.
    let filtered = if filter.is_causal() {
        None
    } else {
        let own = estimate_video(input, &info, m, &|_| {})?;
        Some(filter.apply(&own, &m.params))
    };
    let mut enc = Encoder::create(output, info.width, info.height, &opts)?;
    let kind = enc.sample_kind();
    let sink = &mut |_, f: Mapped| enc.write_frame(&f);
    let filtered = match filtered {
        Some(filtered) => {
            map_video(input, &info, m, &filtered, kind, sink, &|_| {})?;
            filtered
        }
        None => map_video_causal(input, &info, m, &filter, kind, sink, &|_| {})?.1,
    };
    enc.finish()?;
    Ok(filtered)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_rates() {
        assert!(is_video_output(Path::new("a/b.MKV")) && !is_video_output(Path::new("b.ts")));
        assert!(is_video_input(Path::new("b.ts")) && !is_video_input(Path::new("f.exr")));
        for c in [Codec::H264, Codec::Hevc, Codec::Prores, Codec::Av1] {
            assert_eq!(Codec::from_name(c.name()), Some(c));
        }
        assert_eq!(Codec::from_name("mpeg2"), None);
        assert_eq!(rate_of(24.0), (24, 1));
        // 29.97: to a millionth.
        assert_eq!(rate_of(29.97), (29_970_000, 1_000_000));
    }

    #[test]
    fn only_pq_and_hlg_are_mapped() {
        let mut info = VideoInfo {
            width: 2,
            height: 2,
            rate: (25, 1),
            transfer_name: "smpte2084".into(),
            primaries: String::new(),
            matrix: String::new(),
            range: String::new(),
            pix_fmt: String::new(),
            chroma_location: String::new(),
            audio: false,
        };
        let p = Path::new("v.mkv");
        assert_eq!(info.transfer(p).unwrap(), Transfer::Pq);
        info.transfer_name = "arib-std-b67".into();
        assert_eq!(info.transfer(p).unwrap(), Transfer::Hlg);
        info.transfer_name = "bt709".into();
        let e = info.transfer(p).unwrap_err().to_string();
        assert!(e.starts_with("v.mkv: ") && e.contains("SDR"), "{e}");
        info.transfer_name = String::new();
        assert!(info
            .transfer(p)
            .unwrap_err()
            .to_string()
            .contains("no colour transfer"));
        assert_eq!(info.fps(), 25.0);
    }

    /// 16-bit little-endian samples, full range of `bits` bits plus codes outside the
    /// legal range (a decoder hands those over too), from a xorshift generator.
    fn noise_bytes(n: usize, bits: u32, seed: u32) -> Vec<u8> {
        let mut state = seed;
        (0..n)
            .flat_map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                ((state >> 8) as u16 % (1 << bits)).to_le_bytes()
            })
            .collect()
    }

    #[test]
    fn frames_mapped_from_the_decoders_bytes_equal_the_converted_frames_mapping() {
        let path = Path::new("clip.mkv");
        let m = VideoMapping::new(Params::default());
        // Heights that leave the last task of `map_decoded` short, 4:2:0, 4:2:2 and 4:4:4
        // at 10 and 12 bits, and zscale's float wire with hostile values.
        for (w, h, fmt) in [
            (64, 37, "yuv420p10le"),
            (30, 10, "yuv420p12le"),
            (50, 9, "yuv444p12le"),
            (21, 5, "yuv444p10le"),
            (33, 6, "yuv422p10le"),
            (18, 7, "yuv422p12le"),
        ] {
            let info = VideoInfo::for_test(w, h, fmt);
            let wire = Wire::Yuv(info.converted_here().unwrap());
            let bits = if fmt.contains("12") { 12 } else { 10 };
            let raw = noise_bytes(wire.frame_bytes() / 2, bits, 7 + w as u32);
            check_fused(path, &info, &m, &wire, &raw);
        }
        let (w, h) = (41, 11);
        let info = VideoInfo::for_test(w, h, "gbrpf32le");
        let wire = Wire::Float {
            width: w,
            height: h,
            scale: 10_000.0,
        };
        let mut state = 3u32;
        let hostile = [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e-30, 2.0];
        let raw: Vec<u8> = (0..w * h * 3)
            .flat_map(|k| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let v = if k % 17 == 0 {
                    hostile[(state >> 28) as usize % hostile.len()]
                } else {
                    (state >> 8) as f32 / (1u32 << 24) as f32
                };
                v.to_le_bytes()
            })
            .collect();
        check_fused(path, &info, &m, &wire, &raw);
    }

    /// [`map_decoded`] and [`SampledRows::estimate`] on `raw` against [`map_frame`] and
    /// [`hdrtm_core::estimate`] on the whole converted frame, for every output type.
    fn check_fused(path: &Path, info: &VideoInfo, m: &VideoMapping, wire: &Wire, raw: &[u8]) {
        let (w, h) = (info.width, info.height);
        let mut rgb = vec![0f32; w * h * 3];
        wire.frame(raw, &mut rgb);
        let view = ImageView::new(&rgb, w, h, 3).unwrap();
        let est = hdrtm_core::estimate(&view, &m.params, VIDEO_SCALE).unwrap();
        let f = Decoded {
            i: 0,
            wire,
            raw,
            rgb: &[],
        };
        let sampled = SampledRows::new(info).estimate(path, info, m, f).unwrap();
        assert_eq!(format!("{sampled:?}"), format!("{est:?}"), "{w}×{h}");
        // From the converted frame's rows, as the other operators' one-pass path has them.
        let converted = Decoded { rgb: &rgb, ..f };
        let from_rgb = SampledRows::new(info).estimate(path, info, m, converted);
        assert_eq!(
            format!("{:?}", from_rgb.unwrap()),
            format!("{est:?}"),
            "{w}×{h}"
        );
        for kind in [SampleKind::U8, SampleKind::U16, SampleKind::F32] {
            let want = map_frame(path, info, m, 0, &rgb, &est, kind).unwrap();
            let got = map_decoded(path, info, m, f, &est, kind).unwrap();
            let same = match (&got, &want) {
                (Mapped::F32(a), Mapped::F32(b)) => {
                    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()) && a.len() == b.len()
                }
                _ => got == want,
            };
            assert!(same, "{w}×{h} {}, {kind:?}", info.pix_fmt);
        }
    }

    /// Whether ffmpeg and ffprobe run; without them a test skips (counted by the test
    /// script), and fails when `CI` is set. The CLI tests' `common::ffmpeg_present` does the
    /// same; a unit test cannot reach it (it lives in another crate's test tree).
    fn ffmpeg_runs(test: &str) -> bool {
        let runs = |p: &str| {
            Command::new(p)
                .arg("-version")
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if runs("ffmpeg") && runs("ffprobe") {
            return true;
        }
        assert!(
            std::env::var_os("CI").is_none(),
            "ffmpeg/ffprobe not found; required when CI is set"
        );
        eprintln!("note: skipping: ffmpeg not found");
        if let Some(log) = std::env::var_os("HDRTM_SKIP_LOG") {
            let line = format!("hdrtm_pipeline::video::tests::{test}\tffmpeg not found\n");
            let _ = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(log)
                .and_then(|mut f| f.write_all(line.as_bytes()));
        }
        false
    }

    #[test]
    fn the_yuv_conversion_equals_zscales_for_every_format_range_and_siting() {
        if !ffmpeg_runs("the_yuv_conversion_equals_zscales_for_every_format_range_and_siting") {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        // Colour bars and a gradient with hard chroma edges (where a wrong siting or edge
        // rule shows), PQ up to 4000 cd/m²; odd sizes in 4:4:4 (ffmpeg's filters keep 4:2:0
        // and 4:2:2 even).
        let cases = [
            ("yuv420p10le", "left", "tv", "bt2020nc", 64, 36),
            ("yuv420p10le", "topleft", "tv", "bt2020nc", 96, 54),
            ("yuv420p10le", "center", "pc", "bt2020nc", 64, 36),
            ("yuv420p12le", "left", "tv", "bt709", 64, 36),
            ("yuv422p10le", "topleft", "tv", "bt2020nc", 66, 36),
            ("yuv444p12le", "left", "pc", "bt2020nc", 63, 37),
        ];
        for (k, (fmt, loc, range, matrix, w, h)) in cases.into_iter().enumerate() {
            let clip = dir.path().join(format!("c{k}.mkv"));
            let zrange = if range == "tv" { "limited" } else { "full" };
            let zmatrix = if matrix == "bt709" { "709" } else { "2020_ncl" };
            let out = Command::new("ffmpeg")
                .args(["-nostdin", "-v", "error", "-y", "-f", "lavfi", "-i"])
                .arg(format!("testsrc2=s={}x{}:d=0.2:r=10", w + w % 2, h + h % 2))
                .arg("-vf")
                .arg(format!(
                    "format=gbrpf32le,crop={w}:{h}:0:0,zscale=tin=linear:pin=709:npl=4000:t=smpte2084:p=2020:m={zmatrix}:r={zrange},format={fmt}"
                ))
                .args(["-c:v", "ffv1", "-chroma_sample_location", loc])
                .args(["-color_trc", "smpte2084", "-color_primaries", "bt2020"])
                .args(["-colorspace", matrix, "-color_range", range])
                .arg(&clip)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let info = probe(&clip).unwrap();
            assert_eq!(
                (
                    info.pix_fmt.as_str(),
                    info.chroma_location.as_str(),
                    info.width,
                    info.height
                ),
                (fmt, loc, w, h)
            );
            assert!(
                info.decoding().contains("converted by hdrtm"),
                "{}",
                info.decoding()
            );
            let mut ours = Decoder::open(&clip, &info, 1000.0).unwrap();
            assert!(matches!(ours.wire(), Wire::Yuv(_)));
            let mut theirs = Decoder::open_with(&clip, &info, 1000.0, true).unwrap();
            let (mut a, mut b) = (vec![0f32; w * h * 3], vec![0f32; w * h * 3]);
            let mut frames = 0;
            while ours.read_frame(&mut a).unwrap() {
                assert!(theirs.read_frame(&mut b).unwrap());
                // zimg's own EOTF is within 5·10⁻⁴ of ST 2084's; a chroma sample taken from
                // the wrong place is off by tens of percent at the bars' edges.
                // Relative to the pixel's largest channel: the negative channels of colours
                // outside BT.709 are differences of large values.
                let mut worst = (0f32, 0);
                for (p, (pa, pb)) in a.chunks_exact(3).zip(b.chunks_exact(3)).enumerate() {
                    let top = pb.iter().fold(0.05f32, |m, v| m.max(v.abs()));
                    for c in 0..3 {
                        let err = (pa[c] - pb[c]).abs() / top;
                        if err > worst.0 {
                            worst = (err, 3 * p + c);
                        }
                    }
                }
                let (err, i) = worst;
                let px = i / 3;
                assert!(
                    err < 1.5e-3,
                    "{fmt} {loc} {range} {matrix}: frame {frames}, pixel ({}, {}) channel {}: {} vs zscale's {}",
                    px % w,
                    px / w,
                    i % 3,
                    a[i],
                    b[i]
                );
                frames += 1;
            }
            assert!(!theirs.read_frame(&mut b).unwrap());
            assert_eq!(frames, 2);
        }
    }
}
