//! The README cannot drift from the code: its format table and its example output are checked.

mod common;
use common::*;
use std::path::Path;

fn readme() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md")).unwrap()
}

#[test]
fn readme_holds_the_format_table_verbatim() {
    let table = hdrtm_io::formats_markdown();
    assert!(
        readme().contains(&table),
        "README's format table differs from `hdrtm --list-formats`:\n{table}"
    );
    let o = hdrtm(&["--list-formats"]);
    assert_eq!(String::from_utf8_lossy(&o.stdout), table);
}

#[test]
fn readme_opens_with_the_two_commands() {
    let r = readme();
    let first_block = r
        .split("```sh")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    assert!(first_block.contains("data/sample.exr -o sample.png"));
    assert!(first_block.contains("bash scripts/test.sh"));
    assert!(Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/sample.exr")
        .is_file());
}

#[test]
fn readme_memorial_table_is_what_hdrtm_prints() {
    let Some(corpus) = corpus() else { return };
    let o = hdrtm_os([
        corpus.join("radiance/memorial.hdr").as_os_str(),
        "--print-params".as_ref(),
    ]);
    let printed = stderr(&o);
    let r = readme();
    for line in printed.lines().skip(1) {
        assert!(
            r.contains(line),
            "README lacks the line\n{line}\nof\n{printed}"
        );
    }
}

/// The files the README's commands write in the repository's root: the first command's `-o`,
/// the Python example's outputs, the benchmark's synthetic input and output.
fn readme_outputs(r: &str) -> (Vec<String>, Vec<String>) {
    let first = r
        .split("```sh")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    let cli: Vec<String> = first
        .split_whitespace()
        .skip_while(|w| *w != "-o")
        .nth(1)
        .map(str::to_string)
        .into_iter()
        .collect();
    let python = r
        .split("```python")
        .nth(1)
        .unwrap()
        .split("```")
        .next()
        .unwrap();
    let mut py = Vec::new();
    for piece in python.split('"').skip(1).step_by(2) {
        let ext = Path::new(piece).extension().and_then(|e| e.to_str());
        if !piece.starts_with("data/") && matches!(ext, Some("png" | "jpg" | "exr" | "hdr")) {
            py.push(piece.to_string());
        }
    }
    (cli, py)
}

#[test]
fn readme_examples_write_distinct_gitignored_files() {
    let r = readme();
    let (cli, py) = readme_outputs(&r);
    assert_eq!(cli, ["sample.png"]);
    assert!(py.len() >= 2, "{py:?}");
    // The Python example does not overwrite the first command's picture.
    for p in &py {
        assert!(
            !cli.contains(p),
            "the Python example writes {p}, as the first command does"
        );
    }
    let ignore =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.gitignore"))
            .unwrap();
    let mut written: Vec<String> = cli.into_iter().chain(py).collect();
    // The benchmark's commands.
    assert!(r.contains("--example synth -- 8000 4000 big.hdr"));
    assert!(r.contains("hdrtm big.hdr -o out.png"));
    written.extend(["big.hdr".to_string(), "out.png".to_string()]);
    for w in written {
        assert!(
            ignore.lines().any(|l| l.trim() == format!("/{w}")),
            ".gitignore lacks /{w}"
        );
    }
}

#[test]
fn readme_links_stay_inside_the_repository() {
    let r = readme();
    assert!(!r.contains("](../"), "a link points outside the repository");
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/operator.md");
    let doc = std::fs::read_to_string(doc).unwrap();
    assert!(r.contains("](docs/operator.md)"));
    // Every numbered equation of the paper is in the operator's document.
    for n in 1..=6 {
        assert!(
            doc.contains(&format!("(eq. {n})")),
            "docs/operator.md lacks eq. {n}"
        );
    }
}
