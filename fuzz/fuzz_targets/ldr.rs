//! PNG and JPEG (`hdrtm score`'s LDR reader): `hdrtm_cli::ldr::decode_bytes` on arbitrary
//! bytes must return, never panic, and give one luminance per pixel.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok((w, h, lum)) = hdrtm_cli::ldr::decode_bytes(data, &common::limits()) {
        assert_eq!(lum.len(), w * h);
    }
});
