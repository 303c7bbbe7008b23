//! The Ultra HDR / ISO 21496-1 gain-map JPEG container: a primary (SDR) JPEG that carries
//! Adobe/Google `hdrgm` XMP, the ISO 21496-1 version block and a Multi-Picture Format (CIPA
//! DC-007) index, followed by the gain map as a second JPEG with the full metadata in both
//! forms.
//!
//! Written on top of `jpeg-encoder` by hand: the crates that write the container
//! (`ultrahdr-rs`, `ultrahdr-core`) need a newer compiler than this workspace's MSRV or bring
//! their own JPEG codec and HDR-to-SDR pipeline, while hdrtm already has the SDR rendition and
//! needs only the few APP segments below, each a fixed layout of a published standard.

use crate::atomic::AtomicFile;
use crate::ldr::{encode_jpeg, icc_app2};
use crate::{Error, OutputSpace, Result};
use std::path::Path;

/// The gain map's metadata, in log2 units as ISO 21496-1 and `hdrgm` store them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainMapMetadata {
    /// log2 of the smallest boost a gain map code can give (code 0).
    pub gain_min: f64,
    /// log2 of the largest boost (code 255); at least `gain_min`.
    pub gain_max: f64,
    /// The gain map's encoding gamma (1: codes linear in log2 boost).
    pub gamma: f64,
    /// Offset added to the SDR value before the ratio (keeps black finite).
    pub offset_sdr: f64,
    /// Offset added to the HDR value before the ratio.
    pub offset_hdr: f64,
    /// log2 headroom at and below which the display shows the SDR image (0).
    pub capacity_min: f64,
    /// log2 headroom at and above which the full gain is applied.
    pub capacity_max: f64,
}

const XMP_NS: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";
const ISO_NS: &[u8] = b"urn:iso:std:iso:ts:21496:-1\0";
/// The denominator of the ISO block's fractions.
const DENOM: u32 = 1 << 20;

/// `v` as a fraction over [`DENOM`] (ISO 21496-1 stores rationals).
fn frac(v: f64) -> i32 {
    (v * f64::from(DENOM))
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// The ISO 21496-1 metadata block: versions, flags (one channel, maps in the base image's
/// colour space), then numerator/denominator pairs of the headrooms and the channel's
/// min, max, gamma and offsets, big-endian. The primary carries the versions only.
fn iso_block(meta: Option<&GainMapMetadata>) -> Vec<u8> {
    let mut b = ISO_NS.to_vec();
    b.extend([0, 0, 0, 0]); // minimum_version 0, writer_version 0
    let Some(m) = meta else {
        return b;
    };
    b.push(0x40); // not multichannel; use_base_colour_space
    let mut pair = |n: i32| {
        b.extend(n.to_be_bytes());
        b.extend(DENOM.to_be_bytes());
    };
    for v in [
        m.capacity_min,
        m.capacity_max,
        m.gain_min,
        m.gain_max,
        m.gamma,
        m.offset_sdr,
        m.offset_hdr,
    ] {
        pair(frac(v));
    }
    b
}

/// The gain map's XMP (Adobe's `hdrgm` namespace, version 1.0).
fn gain_map_xmp(m: &GainMapMetadata) -> Vec<u8> {
    let xmp = format!(
        r#"<x:xmpmeta xmlns:x="adobe:ns:meta/" x:xmptk="hdrtm"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"><rdf:Description rdf:about="" xmlns:hdrgm="http://ns.adobe.com/hdr-gain-map/1.0/" hdrgm:Version="1.0" hdrgm:GainMapMin="{:.6}" hdrgm:GainMapMax="{:.6}" hdrgm:Gamma="{:.6}" hdrgm:OffsetSDR="{:.6}" hdrgm:OffsetHDR="{:.6}" hdrgm:HDRCapacityMin="{:.6}" hdrgm:HDRCapacityMax="{:.6}" hdrgm:BaseRenditionIsHDR="False"/></rdf:RDF></x:xmpmeta>"#,
        m.gain_min, m.gain_max, m.gamma, m.offset_sdr, m.offset_hdr, m.capacity_min, m.capacity_max
    );
    [XMP_NS, xmp.as_bytes()].concat()
}

/// The primary's XMP: the `hdrgm` version and the Google container directory naming the
/// gain map's length.
fn primary_xmp(gain_map_len: usize) -> Vec<u8> {
    let xmp = format!(
        r#"<x:xmpmeta xmlns:x="adobe:ns:meta/" x:xmptk="hdrtm"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"><rdf:Description rdf:about="" xmlns:Container="http://ns.google.com/photos/1.0/container/" xmlns:Item="http://ns.google.com/photos/1.0/container/item/" xmlns:hdrgm="http://ns.adobe.com/hdr-gain-map/1.0/" hdrgm:Version="1.0"><Container:Directory><rdf:Seq><rdf:li rdf:parseType="Resource"><Container:Item Item:Semantic="Primary" Item:Mime="image/jpeg"/></rdf:li><rdf:li rdf:parseType="Resource"><Container:Item Item:Semantic="GainMap" Item:Mime="image/jpeg" Item:Length="{gain_map_len}"/></rdf:li></rdf:Seq></Container:Directory></rdf:Description></rdf:RDF></x:xmpmeta>"#
    );
    [XMP_NS, xmp.as_bytes()].concat()
}

/// Length of the MPF APP2 payload: `MPF\0`, TIFF header (8), IFD of 3 entries (2 + 36 + 4),
/// two MP entries (32).
const MPF_LEN: usize = 4 + 8 + 2 + 36 + 4 + 32;

/// The MPF index (CIPA DC-007, big-endian TIFF): version `0100`, two images, and their MP
/// entries: the primary (baseline, size `primary_len`, offset 0) and the gain map (size
/// `gain_len`, at `gain_offset` bytes from the TIFF header).
fn mpf(primary_len: u32, gain_len: u32, gain_offset: u32) -> Vec<u8> {
    let mut b = b"MPF\0MM\0\x2a\0\0\0\x08".to_vec();
    b.extend(3u16.to_be_bytes());
    let entry = |b: &mut Vec<u8>, tag: u16, kind: u16, count: u32, value: [u8; 4]| {
        b.extend(tag.to_be_bytes());
        b.extend(kind.to_be_bytes());
        b.extend(count.to_be_bytes());
        b.extend(value);
    };
    entry(&mut b, 0xb000, 7, 4, *b"0100");
    entry(&mut b, 0xb001, 4, 1, 2u32.to_be_bytes());
    // The MP entries follow the IFD: 8 (header) + 2 + 36 + 4 = 50 bytes from the header.
    entry(&mut b, 0xb002, 7, 32, 50u32.to_be_bytes());
    b.extend(0u32.to_be_bytes()); // no next IFD
    for (attr, size, offset) in [
        (0x0003_0000u32, primary_len, 0u32),
        (0, gain_len, gain_offset),
    ] {
        b.extend(attr.to_be_bytes());
        b.extend(size.to_be_bytes());
        b.extend(offset.to_be_bytes());
        b.extend([0, 0, 0, 0]);
    }
    debug_assert_eq!(b.len(), MPF_LEN);
    b
}

/// Encodes a gain-map JPEG: `sdr` (8-bit RGB in `space`, `width × height`) as the primary,
/// `gain` (8-bit codes, one a pixel, the same size) as the gain map, both at `quality`.
/// `path` names the output in errors.
pub fn encode(
    path: &Path,
    sdr: &[u8],
    gain: &[u8],
    (width, height): (u16, u16),
    quality: u8,
    space: OutputSpace,
    meta: &GainMapMetadata,
) -> Result<Vec<u8>> {
    if meta.gain_min.is_nan()
        || meta.gain_max.is_nan()
        || meta.gain_max < meta.gain_min
        || !meta.capacity_max.is_finite()
    {
        return Err(Error::usage(path, "gain map metadata out of order"));
    }
    let xmp = gain_map_xmp(meta);
    let iso = iso_block(Some(meta));
    let gain_jpeg = encode_jpeg(
        path,
        gain,
        (width, height),
        true,
        quality,
        &[(1, &xmp), (2, &iso)],
    )?;
    let pxmp = primary_xmp(gain_jpeg.len());
    let piso = iso_block(None);
    let placeholder = mpf(0, 0, 0);
    let icc = icc_app2(space.icc_profile());
    let mut segments: Vec<(u8, &[u8])> = vec![(1, &pxmp), (2, &piso), (2, &placeholder)];
    segments.extend(icc.iter().map(|s| (2, s.as_slice())));
    let mut primary = encode_jpeg(path, sdr, (width, height), false, quality, &segments)?;
    // Fill in the sizes now that the primary's is known (the segment's size does not change).
    let at = primary
        .windows(placeholder.len())
        .position(|w| w == placeholder.as_slice())
        .ok_or_else(|| Error::format(path, "MPF segment not found in the primary", None))?;
    let too_big = || Error::unsupported(path, "gain-map JPEG larger than 4 GiB");
    let primary_len = u32::try_from(primary.len()).map_err(|_| too_big())?;
    let gain_len = u32::try_from(gain_jpeg.len()).map_err(|_| too_big())?;
    // Offsets count from the TIFF header, just after "MPF\0".
    let header = at + 4;
    let real = mpf(primary_len, gain_len, primary_len - header as u32);
    primary[at..at + MPF_LEN].copy_from_slice(&real);
    primary.extend_from_slice(&gain_jpeg);
    Ok(primary)
}

/// [`encode`], written to `path` atomically (`-`: standard output).
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    std::io::Write::write_all(&mut file, bytes).map_err(|e| Error::io(path, e))?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> GainMapMetadata {
        GainMapMetadata {
            gain_min: 0.0,
            gain_max: 1.5,
            gamma: 1.0,
            offset_sdr: 1.0 / 64.0,
            offset_hdr: 1.0 / 64.0,
            capacity_min: 0.0,
            capacity_max: 2.0,
        }
    }

    #[test]
    fn iso_block_layout() {
        let b = iso_block(Some(&meta()));
        // 28 bytes of name, 4 of versions, 1 of flags, 7 pairs of 8 bytes.
        assert_eq!(b.len(), 28 + 4 + 1 + 7 * 8);
        assert_eq!(b[32], 0x40);
        // The alternate headroom (second pair): 2.0 · 2^20 over 2^20.
        assert_eq!(&b[41..49], &[0, 0x20, 0, 0, 0, 0x10, 0, 0]);
        assert_eq!(iso_block(None).len(), 32);
    }

    #[test]
    fn container_points_at_the_gain_map() {
        let (w, h) = (16u16, 8u16);
        let sdr = vec![128u8; 16 * 8 * 3];
        let gain = vec![40u8; 16 * 8];
        let bytes = encode(
            Path::new("x.jpg"),
            &sdr,
            &gain,
            (w, h),
            90,
            OutputSpace::Srgb,
            &meta(),
        )
        .unwrap();
        let at = bytes.windows(4).position(|w| w == b"MPF\0").unwrap();
        let tiff = at + 4;
        let e2 = tiff + 50 + 16;
        let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
        let (size, offset) = (be(e2 + 4), be(e2 + 8));
        let primary_len = be(tiff + 50 + 4);
        assert_eq!(tiff + offset, primary_len);
        assert_eq!(primary_len + size, bytes.len());
        assert_eq!(&bytes[primary_len..primary_len + 2], &[0xff, 0xd8]);
        assert_eq!(&bytes[bytes.len() - 2..], &[0xff, 0xd9]);
        let xmp = String::from_utf8_lossy(&bytes[..primary_len]);
        assert!(xmp.contains(&format!("Item:Length=\"{size}\"")));
        let gm = String::from_utf8_lossy(&bytes[primary_len..]);
        assert!(gm.contains("hdrgm:GainMapMax=\"1.500000\""));
    }
}
