//! OpenEXR: `hdrtm_io::exr::decode_bytes` (our wrapper over the `exr` crate's block API) on
//! arbitrary bytes must return, never panic; so must a pass-1 read that announces which rows
//! it will read and skips the others (the fast path's partial conversion).
#![no_main]

#[path = "common.rs"]
mod common;

use hdrtm_io::RowReader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok((info, pixels)) = hdrtm_io::exr::decode_bytes(data, &common::exr_options()) {
        assert_eq!(pixels.len(), info.row_len() * info.height);
    }
    let path = std::path::Path::new("<memory>");
    let Ok(mut reader) = hdrtm_io::exr::ExrReader::new(
        path,
        std::io::Cursor::new(data),
        &common::exr_options(),
    ) else {
        return;
    };
    let info = reader.info().clone();
    reader.announce_rows(std::sync::Arc::new(|y| y % 3 == 1));
    let mut row = vec![0f32; info.row_len()];
    for y in 0..info.height {
        let r = if y % 3 == 1 {
            reader.read_row(&mut row)
        } else {
            reader.skip_row()
        };
        if r.is_err() {
            break;
        }
    }
});
