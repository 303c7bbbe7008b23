// Shared by the fuzz targets (included with `#[path]`): small limits, so that a header that
// claims a huge image is refused rather than allocated, and libFuzzer's 2 GB RSS cap is never
// what stops an input.
#![allow(dead_code)]

use hdrtm_io::{Limits, OpenOptions};

pub fn limits() -> Limits {
    Limits {
        max_width: 1 << 14,
        max_height: 1 << 14,
        max_pixels: 1 << 20,
        max_alloc: 64 << 20,
    }
}

pub fn exr_options() -> OpenOptions {
    OpenOptions {
        limits: limits(),
        exr_part: None,
        ..OpenOptions::default()
    }
}
