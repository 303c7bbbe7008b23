//! What an installed `hdrtm` brings besides the tone mapper: shell completions that bash
//! loads, manual pages that `man` renders (one per subcommand), and `--version` naming the
//! commit of a checkout build.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

/// The subcommands `hdrtm help` lists (its own `help` aside), read from the help text so the
/// test does not repeat the clap definition.
fn subcommands() -> Vec<String> {
    let o = hdrtm(&["help"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let list = text
        .split("Commands:\n")
        .nth(1)
        .expect("a Commands: section");
    let names: Vec<String> = list
        .lines()
        .take_while(|l| !l.trim().is_empty())
        .filter(|l| l.starts_with("  ") && !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != "help")
        .map(str::to_owned)
        .collect();
    assert!(names.len() >= 6, "too few subcommands in {list}");
    names
}

#[test]
fn bash_loads_the_completion() {
    let bin = env!("CARGO_BIN_EXE_hdrtm");
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "source <('{bin}' completions bash) && complete -p hdrtm"
        ))
        .output()
        .expect("run bash");
    assert!(o.status.success(), "bash: {}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.trim_end().ends_with("-F _hdrtm hdrtm"),
        "complete -p: {out}"
    );
    // Completing `hdrtm seq` offers the subcommand, and `hdrtm --op` the long option.
    let ask = |words: &str, cword: usize| {
        let script = format!(
            "source <('{bin}' completions bash); COMP_WORDS=({words}); COMP_CWORD={cword}; \
             COMP_LINE='{words}'; COMP_POINT=${{#COMP_LINE}}; _hdrtm hdrtm; \
             printf '%s\\n' \"${{COMPREPLY[@]}}\""
        );
        let o = Command::new("bash").arg("-c").arg(script).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    assert!(ask("hdrtm seq", 1).lines().any(|w| w == "sequence"));
    assert!(ask("hdrtm --oper", 1).lines().any(|w| w == "--operator"));
}

#[test]
fn every_shell_gets_a_script_naming_every_subcommand() {
    let subs = subcommands();
    for (shell, marker) in [
        ("bash", "complete -F _hdrtm"),
        ("zsh", "#compdef hdrtm"),
        ("fish", "complete -c hdrtm"),
        ("powershell", "Register-ArgumentCompleter"),
    ] {
        let o = hdrtm(&["completions", shell]);
        assert!(o.status.success(), "{shell}: {}", stderr(&o));
        let script = String::from_utf8(o.stdout).unwrap();
        assert!(script.contains(marker), "{shell}: no {marker:?}");
        for s in &subs {
            assert!(script.contains(s.as_str()), "{shell}: no {s}");
        }
    }
    let o = hdrtm(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tcsh"), "{}", stderr(&o));
}

/// Renders a roff page as `man -l` does (groff when man is missing); `None` when neither is
/// installed (a skip; a failure under CI, where scripts/test.sh installs man-db).
fn render(page: &Path) -> Option<String> {
    let has = |tool: &str| {
        Command::new(tool)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let mut cmd = if has("man") {
        let mut c = Command::new("man");
        c.arg("-l").arg(page);
        c
    } else if has("groff") {
        let mut c = Command::new("groff");
        c.args(["-man", "-Tutf8", "-ww"]).arg(page);
        c
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "neither man nor groff is installed; required when CI is set"
        );
        skipped("neither man nor groff is installed");
        return None;
    };
    // Plain text, no pager, warnings on stderr.
    let o = cmd
        .env("MANPAGER", "cat")
        .env("PAGER", "cat")
        .env("MANWIDTH", "100")
        .env("MAN_KEEP_FORMATTING", "")
        .env("LC_ALL", "C.UTF-8")
        .output()
        .expect("run man");
    assert!(o.status.success(), "{}: {}", page.display(), stderr(&o));
    let err = stderr(&o);
    assert!(err.trim().is_empty(), "{}: {err}", page.display());
    // Words as read: justification's runs of spaces and hyphenation's line breaks undone.
    let text = String::from_utf8_lossy(&o.stdout);
    let words = text.split_whitespace().collect::<Vec<_>>().join(" ");
    Some(words.replace("\u{2010} ", ""))
}

#[test]
fn man_writes_one_rendering_page_per_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let mandir = dir.path().join("share/man/man1");
    let o = hdrtm_os(["man".as_ref(), "--dir".as_ref(), mandir.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut expected: Vec<String> = subcommands()
        .iter()
        .map(|s| format!("hdrtm-{s}.1"))
        .collect();
    expected.push("hdrtm.1".into());
    expected.sort();
    let mut written: Vec<String> = std::fs::read_dir(&mandir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    written.sort();
    // Exactly the pages: no temporary left beside them.
    assert_eq!(written, expected);

    for name in &written {
        let Some(text) = render(&mandir.join(name)) else {
            return;
        };
        let title = name.trim_end_matches(".1");
        for section in ["NAME", "SYNOPSIS", "OPTIONS"] {
            assert!(text.contains(section), "{name}: no {section}\n{text}");
        }
        assert!(text.contains(&format!("{title} -")), "{name}: no name line");
    }
    let main = render(&mandir.join("hdrtm.1")).unwrap();
    for s in subcommands() {
        assert!(
            main.contains(&format!("hdrtm-{s}(1)")),
            "hdrtm.1 does not name hdrtm-{s}(1)"
        );
    }
    let seq = render(&mandir.join("hdrtm-sequence.1")).unwrap();
    assert!(seq.contains("--time-constant"), "{seq}");

    // Plain `hdrtm man` prints the main page, the same bytes.
    let o = hdrtm(&["man"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(o.stdout, std::fs::read(mandir.join("hdrtm.1")).unwrap());
}

#[test]
fn man_into_an_unwritable_place_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let target = file.join("man1");
    let o = hdrtm_os(["man".as_ref(), "--dir".as_ref(), target.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains(&target.display().to_string()),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

#[test]
fn version_names_the_commit_of_a_checkout() {
    let o = hdrtm(&["--version"]);
    assert!(o.status.success());
    let line = String::from_utf8(o.stdout).unwrap();
    let version = env!("CARGO_PKG_VERSION");
    let manifest = env!("CARGO_MANIFEST_DIR");
    let git = |args: &[&str]| {
        Command::new("git")
            .arg("-C")
            .arg(manifest)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8(o.stdout).unwrap().trim().to_owned())
    };
    let tracked = git(&["ls-files", "--error-unmatch", "Cargo.toml"]).is_some();
    match git(&["rev-parse", "--short=12", "HEAD"]).filter(|_| tracked) {
        Some(commit) => assert_eq!(line, format!("hdrtm {version} ({commit})\n")),
        None => assert_eq!(line, format!("hdrtm {version}\n")),
    }
}
