//! `--score-table`: TMQI of every operator on every HDR file of a directory, as Markdown.

use super::{prepare, run_operator, CompareArgs};
use anyhow::{bail, Context};
use hdrtm_cli::say;
use hdrtm_core::operators::Operator;
use hdrtm_core::Params;
use std::path::{Path, PathBuf};

fn is_hdr_file(p: &Path) -> bool {
    p.is_file()
        && p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "hdr" | "exr" | "pfm"))
}

pub(super) fn score_table(
    dir: &Path,
    args: &CompareArgs,
    ops: &[Operator],
    params: &Params,
) -> anyhow::Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_hdr_file(p))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no .hdr, .exr or .pfm files", dir.display());
    }
    let mut failed = 0usize;
    let mut rows: Vec<(String, Vec<Option<f64>>, Option<String>)> = Vec::new();
    for f in &files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        match prepare(f, args.max_size, params, false) {
            Ok(p) => {
                let scores = ops
                    .iter()
                    .map(|&op| {
                        run_operator(op, &p, params, hdrtm_io::OutputSpace::Srgb)
                            .tmqi
                            .ok()
                            .map(|t| t.q)
                    })
                    .collect();
                rows.push((name, scores, None));
            }
            Err(e) => {
                say!("hdrtm: error: {e:#}");
                failed += 1;
                rows.push((name, vec![None; ops.len()], Some("unreadable".into())));
            }
        }
    }
    let mut md = String::new();
    md.push_str(&format!(
        "TMQI Q (Yeganeh & Wang 2013; higher is better) of each operator on {} files in `{}`{}. \
         n/a: operator not available, image unreadable or smaller than 161×161.\n\n",
        files.len(),
        dir.display(),
        if args.max_size > 0 {
            format!(", downscaled to fit {0}×{0} px", args.max_size)
        } else {
            String::new()
        }
    ));
    md.push_str("| image |");
    for op in ops {
        md.push_str(&format!(" {} |", op.name()));
    }
    md.push_str("\n|:---|");
    for _ in ops {
        md.push_str("---:|");
    }
    md.push('\n');
    let cell = |v: Option<f64>| v.map_or("n/a".to_string(), |q| format!("{q:.4}"));
    for (name, scores, _) in &rows {
        md.push_str(&format!("| {} |", name.replace('|', "\\|")));
        for s in scores {
            md.push_str(&format!(" {} |", cell(*s)));
        }
        md.push('\n');
    }
    md.push_str("| **mean** |");
    for i in 0..ops.len() {
        let v: Vec<f64> = rows.iter().filter_map(|r| r.1[i]).collect();
        let mean = (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let mut s = cell(mean);
        if mean.is_some() && v.len() < rows.len() {
            s = format!("{s} ({} of {})", v.len(), rows.len());
        }
        md.push_str(&format!(" {s} |"));
    }
    md.push('\n');
    match &args.output {
        Some(o) => {
            let mut f = hdrtm_io::atomic::AtomicFile::create(o)?;
            f.write_all_named(md.as_bytes())?;
            f.commit()?;
        }
        None => hdrtm_cli::stdio::out(&md).map_err(anyhow::Error::msg)?,
    }
    if failed > 0 {
        bail!("{failed} of {} files could not be read", files.len());
    }
    Ok(())
}
