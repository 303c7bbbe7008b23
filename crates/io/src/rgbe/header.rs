//! The text header and resolution string (Radiance's `getheader`, `str2resolu`).

use super::Src;
use crate::{Error, Result};
use std::io::Read;
use std::path::Path;

/// Headers longer than this are not Radiance files (real ones are a few hundred bytes).
const MAX_HEADER: u64 = 1 << 20;
/// Longest resolution string accepted (`-Y 4294967295 +X 4294967295` is 27 bytes).
const MAX_RESOLUTION_LINE: usize = 256;

/// The pixel encoding named by the header's `FORMAT=` line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PixelFormat {
    Rgbe,
    Xyze,
}

/// Scan order from the resolution string, as Radiance's `YMAJOR`, `YDECR`, `XDECR` bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Orientation {
    /// Scanlines are rows (`±Y` first) rather than columns.
    pub(super) y_major: bool,
    /// Y runs from the top down (`-Y`).
    pub(super) y_decr: bool,
    /// X runs right to left (`-X`).
    pub(super) x_decr: bool,
}

impl Orientation {
    pub(super) fn label(self) -> String {
        let y = if self.y_decr { "-Y" } else { "+Y" };
        let x = if self.x_decr { "-X" } else { "+X" };
        if self.y_major {
            format!("{y} {x}")
        } else {
            format!("{x} {y}")
        }
    }

    /// Rows can be decoded as they are read: scanlines are rows, top one first.
    pub(super) fn streams(self) -> bool {
        self.y_major && self.y_decr
    }

    /// Where file scanline `s`, position `p` appears in the standard (top-down, left-to-right)
    /// image of `width × height`: Radiance's `pix2loc` with y counted down from the top.
    pub(super) fn to_row_col(
        self,
        s: usize,
        p: usize,
        width: usize,
        height: usize,
    ) -> (usize, usize) {
        let (x, y) = if self.y_major { (p, s) } else { (s, p) };
        let col = if self.x_decr { width - 1 - x } else { x };
        let row = if self.y_decr { y } else { height - 1 - y };
        (row, col)
    }
}

/// What the header says.
pub(super) struct Header {
    pub(super) format: PixelFormat,
    pub(super) exposure: Option<f64>,
    pub(super) primaries: Option<[f64; 8]>,
    pub(super) orientation: Orientation,
    pub(super) width: u64,
    pub(super) height: u64,
    pub(super) notes: Vec<(String, String)>,
}

/// Whether a header byte can appear in text (tabs, CR, form feed, printable ASCII, UTF-8).
fn is_text(b: u8) -> bool {
    matches!(b, b'\t' | b'\r' | 0x0b | 0x0c | 0x20..=0x7e | 0x80..)
}

/// Reads one line, without its `\n`, into `line`. `Ok(false)` if the file ends first.
/// Fails on non-text bytes and on lines that would pass `max` bytes in all.
fn read_line<R: Read>(
    src: &mut Src<R>,
    path: &Path,
    line: &mut Vec<u8>,
    max: u64,
    what: &str,
) -> Result<bool> {
    line.clear();
    loop {
        let at = src.offset();
        let b = match src.byte().map_err(|e| Error::io(path, e))? {
            Some(b) => b,
            None => return Ok(false),
        };
        if b == b'\n' {
            return Ok(true);
        }
        if !is_text(b) {
            return Err(Error::format(
                path,
                format!("not a Radiance file: binary data (byte {b:#04x}) in the {what}"),
                Some(at),
            ));
        }
        if at >= max {
            return Err(Error::format(
                path,
                format!("not a Radiance file: the {what} is longer than {max} bytes"),
                Some(at),
            ));
        }
        line.push(b);
    }
}

fn parse_numbers<const N: usize>(s: &str) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    let mut it = s.split_ascii_whitespace();
    for v in &mut out {
        *v = it.next()?.parse().ok().filter(|x: &f64| x.is_finite())?;
    }
    it.next().is_none().then_some(out)
}

pub(super) fn parse_header<R: Read>(src: &mut Src<R>, path: &Path) -> Result<Header> {
    let mut format = PixelFormat::Rgbe;
    let mut exposure: Option<f64> = None;
    let mut primaries = None;
    let mut notes = Vec::new();
    let mut line = Vec::new();
    loop {
        let at = src.offset();
        if !read_line(src, path, &mut line, MAX_HEADER, "header")? {
            return Err(Error::format(
                path,
                "truncated, or not a Radiance file: the file ends inside the header",
                Some(src.offset()),
            ));
        }
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        if line.is_empty() {
            break;
        }
        let text = String::from_utf8_lossy(&line);
        if let Some(sig) = text.strip_prefix("#?") {
            notes.push(("signature".into(), sig.trim().to_string()));
        } else if let Some(v) = text.strip_prefix("FORMAT=") {
            format = match v.trim() {
                "32-bit_rle_rgbe" => PixelFormat::Rgbe,
                "32-bit_rle_xyze" => PixelFormat::Xyze,
                other => {
                    return Err(Error::unsupported(
                        path,
                        format!(
                            "pixel format FORMAT={other} (only 32-bit_rle_rgbe and \
                             32-bit_rle_xyze are Radiance pictures)"
                        ),
                    ))
                }
            };
        } else if let Some(v) = text.strip_prefix("EXPOSURE=") {
            match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => {
                    exposure = Some(exposure.unwrap_or(1.0) * x);
                }
                _ => {
                    return Err(Error::format(
                        path,
                        format!("EXPOSURE= must be a positive number, not '{}'", v.trim()),
                        Some(at),
                    ))
                }
            }
        } else if let Some(v) = text.strip_prefix("COLORCORR=") {
            notes.push(("COLORCORR".into(), format!("{} (ignored)", v.trim())));
        } else if let Some(v) = text.strip_prefix("PRIMARIES=") {
            primaries = parse_numbers::<8>(v);
            let note = if primaries.is_some() {
                v.trim().to_string()
            } else {
                format!("{} (unparsable)", v.trim())
            };
            notes.push(("PRIMARIES".into(), note));
        }
    }
    if format == PixelFormat::Xyze
        && primaries.is_none()
        && notes.iter().any(|n| n.0 == "PRIMARIES")
    {
        return Err(Error::format(
            path,
            "PRIMARIES= needs 8 numbers to convert XYZE to RGB",
            None,
        ));
    }

    let at = src.offset();
    let found = read_line(
        src,
        path,
        &mut line,
        at + MAX_RESOLUTION_LINE as u64,
        "resolution string",
    )?;
    if !found {
        return Err(Error::truncated(
            path,
            "the resolution string",
            Some(src.offset()),
        ));
    }
    let text = String::from_utf8_lossy(&line);
    let (orientation, width, height) = parse_resolution(text.trim()).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "not a Radiance file: bad resolution string '{}' (expected e.g. '-Y 480 +X 640')",
                text.trim()
            ),
            Some(at),
        )
    })?;
    Ok(Header {
        format,
        exposure,
        primaries,
        orientation,
        width,
        height,
        notes,
    })
}

/// Parses `±A n ±B m` with {A, B} = {X, Y} into the orientation, width and height.
fn parse_resolution(s: &str) -> Option<(Orientation, u64, u64)> {
    let t: Vec<&str> = s.split_ascii_whitespace().collect();
    if t.len() != 4 {
        return None;
    }
    let axis = |a: &str| -> Option<(bool, u8)> {
        match a.as_bytes() {
            [sign @ (b'+' | b'-'), ax @ (b'X' | b'Y')] => Some((*sign == b'-', *ax)),
            _ => None,
        }
    };
    let num = |n: &str| -> Option<u64> {
        n.bytes()
            .all(|b| b.is_ascii_digit())
            .then(|| n.parse().ok())?
    };
    let (d1, a1) = axis(t[0])?;
    let (d2, a2) = axis(t[2])?;
    let (n1, n2) = (num(t[1])?, num(t[3])?);
    if a1 == a2 {
        return None;
    }
    let y_major = a1 == b'Y';
    let (y_decr, x_decr, height, width) = if y_major {
        (d1, d2, n1, n2)
    } else {
        (d2, d1, n2, n1)
    };
    Some((
        Orientation {
            y_major,
            y_decr,
            x_decr,
        },
        width,
        height,
    ))
}

#[cfg(test)]
mod tests {
    use super::super::test_files::{decode, expect_format_error};
    use super::MAX_HEADER;
    use crate::Error;

    #[test]
    fn malformed_headers_are_errors() {
        expect_format_error(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", "not a Radiance file");
        expect_format_error(
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n",
            "ends inside the header",
        );
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +Y 10\n", "bad resolution");
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +X -10\n", "bad resolution");
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +X 10", "truncated");
        expect_format_error(b"#?RADIANCE\nEXPOSURE=0\n\n-Y 1 +X 1\n", "EXPOSURE");
        expect_format_error(b"#?RADIANCE\nEXPOSURE=abc\n\n-Y 1 +X 1\n", "EXPOSURE");
        expect_format_error(b"#?RADIANCE\n\n-Y 0 +X 1\n", "empty");
        let long = vec![b'a'; (MAX_HEADER + 10) as usize];
        expect_format_error(&long, "longer than");
        assert!(matches!(
            decode(b"#?RADIANCE\nFORMAT=32-bit_rle_foo\n\n-Y 1 +X 1\n\0\0\0\0"),
            Err(Error::Unsupported { message, .. }) if message.contains("32-bit_rle_foo")
        ));
    }
}
