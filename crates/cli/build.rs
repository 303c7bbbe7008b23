//! Sets `HDRTM_VERSION` for `hdrtm --version`: the package version, followed by the git commit
//! when this crate is built from a git checkout in which its `Cargo.toml` is tracked. From a
//! crate or sdist tarball, without git, or in any other repository (an sdist unpacked inside
//! someone's checkout), it is just the version; nothing here can fail the build.

use std::path::Path;
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?;
    Some(s.trim().to_owned())
}

fn main() {
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let dir = std::env::var_os("CARGO_MANIFEST_DIR").map(std::path::PathBuf::from);
    let commit = dir.as_deref().and_then(|dir| {
        // Only this project's checkout: Cargo.toml must be a tracked file of the repository.
        git(dir, &["ls-files", "--error-unmatch", "Cargo.toml"])?;
        let commit = git(dir, &["rev-parse", "--short=12", "HEAD"])?;
        // Rebuild when HEAD moves: HEAD itself, the branch file it names, packed refs.
        for p in ["HEAD", "packed-refs"] {
            if let Some(f) = git(
                dir,
                &["rev-parse", "--path-format=absolute", "--git-path", p],
            ) {
                println!("cargo:rerun-if-changed={f}");
            }
        }
        if let Some(branch) = git(dir, &["symbolic-ref", "-q", "HEAD"]) {
            if let Some(f) = git(
                dir,
                &["rev-parse", "--path-format=absolute", "--git-path", &branch],
            ) {
                println!("cargo:rerun-if-changed={f}");
            }
        }
        Some(commit)
    });
    println!("cargo:rerun-if-changed=build.rs");
    match commit {
        Some(c) => println!("cargo:rustc-env=HDRTM_VERSION={version} ({c})"),
        None => println!("cargo:rustc-env=HDRTM_VERSION={version}"),
    }
}
