//! `--params` files on arbitrary text: `hdrtm_pipeline::parse_params` itself, then its steps
//! one by one: parse `Params` (bare, or under "params" with an optional "estimate"),
//! validate, and for valid parameters and a deserialised estimate build a `Mapper` and map a
//! row: outputs in [0, 1].
#![no_main]

use hdrtm_core::{Estimate, Mapper, OutputBuf, Params};
use libfuzzer_sys::fuzz_target;
use serde_json::Value;

fn check_mapping(est: &Estimate, params: &Params) {
    let Ok(mapper) = Mapper::new(est, params) else {
        return;
    };
    let src = [
        0.0,
        1.0,
        1e-30,
        f32::NAN,
        f32::INFINITY,
        -1.0,
        1e30,
        0.5,
        2.0,
        f32::MAX,
        1e-45,
        7.0,
    ];
    let mut dst = [0.0f32; 12];
    if mapper.map_row(&src, 3, OutputBuf::F32(&mut dst), 3).is_ok() {
        for v in dst {
            assert!((0.0..=1.0).contains(&v), "output {v} out of [0, 1]");
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(p) = hdrtm_pipeline::parse_params(text) {
        let _ = p.validate();
    }
    // Bare parameter objects, as `serde_json::from_str::<Params>`.
    if let Ok(p) = serde_json::from_str::<Params>(text) {
        let _ = p.validate();
    }
    let _ = serde_json::from_str::<Estimate>(text);
    // The `parse_params` shape.
    let Ok(v) = serde_json::from_str::<Value>(text) else {
        return;
    };
    let v = match v {
        Value::Array(mut a) if a.len() == 1 => a.remove(0),
        v => v,
    };
    let Some(p) = v.get("params") else {
        if let Ok(p) = serde_json::from_value::<Params>(v) {
            let _ = p.validate();
        }
        return;
    };
    let Ok(params) = serde_json::from_value::<Params>(p.clone()) else {
        return;
    };
    let _ = params.validate();
    if let Some(e) = v.get("estimate") {
        if let Ok(est) = serde_json::from_value::<Estimate>(e.clone()) {
            let fixed = est.fixed_params(&params);
            if fixed.validate().is_ok() {
                check_mapping(&est, &fixed);
            }
        }
    }
});
