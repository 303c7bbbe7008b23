//! Where each input's output goes.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Resolves the output of every input from `-o`: a file (one input), a directory (existing or
/// ending in a path separator: `DIR/{stem}.png`), or a pattern with `{stem}`, `{name}` or
/// `{index}`. Refuses two inputs mapping to one output and an output that is an input.
pub fn resolve(inputs: &[PathBuf], output: &str) -> Result<Vec<PathBuf>, String> {
    resolve_as(inputs, output, None)
}

/// [`resolve`] with the output format given (`--format`): outputs then need no known
/// extension, a directory gets `{stem}.EXT` of that format, and `-` is standard output (one
/// input only). Without a format, `-` is refused: standard output has no extension.
pub fn resolve_as(
    inputs: &[PathBuf],
    output: &str,
    format: Option<&str>,
) -> Result<Vec<PathBuf>, String> {
    if output == "-" {
        if format.is_none() {
            return Err("-o - (standard output) needs --format png|jpg|exr|pfm|hdr".to_string());
        }
        if inputs.len() != 1 {
            return Err(format!(
                "-o - (standard output) takes one input, not {}",
                inputs.len()
            ));
        }
        return Ok(vec![PathBuf::from("-")]);
    }
    let ext = format.unwrap_or("png");
    let is_pattern = ["{stem}", "{name}", "{index}"]
        .iter()
        .any(|t| output.contains(t));
    let is_dir = output.ends_with('/')
        || output.ends_with(std::path::MAIN_SEPARATOR)
        || Path::new(output).is_dir();
    let outs: Vec<PathBuf> = if is_pattern {
        inputs
            .iter()
            .enumerate()
            .map(|(i, input)| PathBuf::from(expand(output, input, i)))
            .collect()
    } else if is_dir {
        inputs
            .iter()
            .map(|input| Path::new(output).join(format!("{}.{ext}", stem(input))))
            .collect()
    } else if inputs.len() == 1 {
        vec![PathBuf::from(output)]
    } else {
        return Err(format!(
            "{} inputs but one output file '{output}': give a directory (ending in '/') or a pattern with {{stem}}",
            inputs.len()
        ));
    };
    let mut seen = HashSet::new();
    for o in &outs {
        if format.is_none() && hdrtm_io::OutputFormat::from_path(o).is_none() {
            return Err(format!(
                "{}: unknown output extension (use .png, .jpg, .exr, .pfm or .hdr)",
                o.display()
            ));
        }
        if !seen.insert(normalize(o)) {
            return Err(format!(
                "two inputs would be written to the same output {}",
                o.display()
            ));
        }
    }
    let ins: HashSet<PathBuf> = inputs.iter().map(|p| normalize(p)).collect();
    for o in &outs {
        if ins.contains(&normalize(o)) {
            return Err(format!("{}: refusing to overwrite an input", o.display()));
        }
    }
    Ok(outs)
}

fn stem(p: &Path) -> String {
    if p.as_os_str() == "-" {
        return "stdin".into();
    }
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "image".into())
}

fn expand(pattern: &str, input: &Path, index: usize) -> String {
    let name = input
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    pattern
        .replace("{stem}", &stem(input))
        .replace("{name}", &name)
        .replace("{index}", &index.to_string())
}

/// The canonical path when the file exists (so `a/../x.hdr` and `x.hdr` compare equal),
/// else the canonical parent joined with the name.
fn normalize(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    let parent = p
        .parent()
        .filter(|q| !q.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (parent.canonicalize(), p.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => p.to_path_buf(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(v: &[&str]) -> Vec<PathBuf> {
        v.iter().map(PathBuf::from).collect()
    }

    #[test]
    fn single_file_directory_and_pattern() {
        assert_eq!(resolve(&p(&["a/x.hdr"]), "y.jpg").unwrap(), p(&["y.jpg"]));
        assert_eq!(
            resolve(&p(&["a/x.hdr", "b/y.exr"]), "out/").unwrap(),
            p(&["out/x.png", "out/y.png"])
        );
        assert_eq!(
            resolve(&p(&["a/x.hdr", "b/y.exr"]), "o/{index}-{stem}.exr").unwrap(),
            p(&["o/0-x.exr", "o/1-y.exr"])
        );
    }

    #[test]
    fn standard_output_and_given_formats() {
        assert_eq!(resolve_as(&p(&["-"]), "-", Some("png")).unwrap(), p(&["-"]));
        assert!(resolve(&p(&["x.hdr"]), "-")
            .unwrap_err()
            .contains("--format"));
        assert!(resolve_as(&p(&["a.hdr", "b.hdr"]), "-", Some("exr"))
            .unwrap_err()
            .contains("one input"));
        assert_eq!(
            resolve_as(&p(&["a/x.hdr", "-"]), "o/", Some("exr")).unwrap(),
            p(&["o/x.exr", "o/stdin.exr"])
        );
        assert_eq!(
            resolve_as(&p(&["x.hdr"]), "y.img", Some("pfm")).unwrap(),
            p(&["y.img"])
        );
        assert!(resolve(&p(&["x.hdr"]), "y.img").is_err());
    }

    #[test]
    fn refusals() {
        assert!(resolve(&p(&["x.hdr", "y.hdr"]), "z.png")
            .unwrap_err()
            .contains("2 inputs"));
        assert!(resolve(&p(&["a/x.hdr", "b/x.hdr"]), "out/")
            .unwrap_err()
            .contains("same output"));
        assert!(resolve(&p(&["x.hdr"]), "x.hdr")
            .unwrap_err()
            .contains("overwrite an input"));
        assert!(resolve(&p(&["x.hdr"]), "x.tiff")
            .unwrap_err()
            .contains("extension"));
    }
}
