//! Parameter files (`hdrtm --params FILE`): a parameter object, or a saved report (`--json`)
//! whose estimate is then applied as it was.

use crate::{Error, Result};
use hdrtm_core::{Estimate, Params};
use serde_json::Value;
use std::path::Path;

/// The largest parameter file read: a saved estimate is a few KB.
pub const MAX_PARAMS_FILE: u64 = 1 << 20;

/// Reads the parameter file `path` (at most [`MAX_PARAMS_FILE`] bytes): see [`parse_params`].
pub fn read_params_file(path: &Path) -> Result<Params> {
    let fail = |message: String| Error::ParamsFile {
        path: path.to_path_buf(),
        message,
    };
    let text = read_bounded(path, MAX_PARAMS_FILE).map_err(fail)?;
    parse_params(&text).map_err(fail)
}

/// The parameters a parameter file's text holds: a [`Params`] object, a report of
/// `hdrtm --json` (its `params` with its `estimate`'s adaptation, white and luminance scale
/// fixed) or a list of one such report. `Err` says what is wrong.
pub fn parse_params(text: &str) -> Result<Params, String> {
    let v: Value = serde_json::from_str(text).map_err(|e| format!("not valid JSON: {e}"))?;
    let v = match v {
        Value::Array(mut a) if a.len() == 1 => a.remove(0),
        Value::Array(_) => return Err("holds several estimates; keep the one to apply".into()),
        v => v,
    };
    if let Some(p) = v.get("params") {
        let params: Params =
            serde_json::from_value(p.clone()).map_err(|e| format!("in \"params\": {e}"))?;
        match v.get("estimate") {
            Some(e) => {
                let est: Estimate = serde_json::from_value(e.clone())
                    .map_err(|e| format!("in \"estimate\": {e}"))?;
                Ok(est.fixed_params(&params))
            }
            None => Ok(params),
        }
    } else {
        serde_json::from_value(v).map_err(|e| format!("not a parameter object: {e}"))
    }
}

/// Reads the text file `path` of at most `max` bytes. `Err` says what is wrong, without the
/// file's name (a bigger file, `/dev/zero` or a never-ending pipe is refused once `max`
/// bytes are read).
pub fn read_bounded(path: &Path, max: u64) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > max {
        return Err(format!(
            "larger than {} KiB, too large for a parameter file",
            max >> 10
        ));
    }
    String::from_utf8(bytes).map_err(|_| "not UTF-8 text".to_string())
}
