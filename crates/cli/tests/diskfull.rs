//! A full disk is bad input too: every output the tool writes, on a small tmpfs filled to
//! many levels, with and without an existing output. Each run must either succeed with a
//! complete file (the same bytes as on a roomy disk) or fail with exit 1 naming the file and
//! "no space", leaving the old output intact and no temporary behind. Needs root (to mount a
//! tmpfs) and Linux; elsewhere it skips with a note.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The tmpfs, in KiB: the size the issue reproduces with.
const TMPFS_KIB: usize = 1024;
/// Fill levels: every 50 KiB from empty to full.
const STEP_KIB: usize = 50;

struct Mount(PathBuf);

impl Mount {
    fn new(dir: &Path) -> Option<Mount> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={TMPFS_KIB}k")])
            .arg("tmpfs")
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Mount(dir.to_path_buf()))
    }

    fn clear(&self) {
        for e in std::fs::read_dir(&self.0).unwrap() {
            std::fs::remove_file(e.unwrap().path()).unwrap();
        }
    }

    /// Writes `kib` KiB of filler, as much as fits.
    fn fill(&self, kib: usize) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.0.join("fill")).unwrap();
        let block = vec![0u8; 1024];
        for _ in 0..kib {
            if f.write_all(&block).is_err() {
                break;
            }
        }
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn skip(reason: &str) {
    skipped(reason);
}

/// A 256 × 256 crop of the bundled sample, as PFM: small enough that most outputs fit in
/// the tmpfs at low fill levels and land in the writers' last buffer.
fn input(dir: &Path) -> PathBuf {
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/sample.exr");
    let (info, data) =
        hdrtm_io::read_image(&sample, &hdrtm_io::OpenOptions::default()).expect("sample");
    let (w, c) = (256, info.channels);
    let mut rgb = Vec::with_capacity(w * w * 3);
    for y in 0..w {
        for x in 0..w {
            let p = &data[(y * info.width + x) * c..][..3];
            rgb.extend_from_slice(p);
        }
    }
    let p = dir.join("crop.pfm");
    write_pfm(&p, w, w, &rgb);
    p
}

/// One kind of output: its file name and the arguments that write it to `out`.
struct Case {
    name: &'static str,
    args: fn(&Path, &Path, &Path) -> Vec<String>,
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// `hdrtm IN -o OUT`.
fn map(i: &Path, _: &Path, o: &Path) -> Vec<String> {
    vec![s(i), "-o".into(), s(o)]
}

/// `hdrtm sequence IN IN -o FRAMES/{index}.png --force FLAG OUT`: a side output of a
/// sequence (the frames themselves go elsewhere).
fn sequence(i: &Path, frames: &Path, flag: &str, o: &Path) -> Vec<String> {
    let pattern = s(&frames.join("{index}.png"));
    let args = [
        "sequence",
        &s(i),
        &s(i),
        "-o",
        &pattern,
        "--force",
        flag,
        &s(o),
    ];
    args.iter().map(|x| x.to_string()).collect()
}

const CASES: &[Case] = &[
    Case {
        name: "out.png",
        args: map,
    },
    Case {
        name: "out.jpg",
        args: map,
    },
    Case {
        name: "out.exr",
        args: map,
    },
    Case {
        name: "out.pfm",
        args: map,
    },
    Case {
        name: "out.hdr",
        args: map,
    },
    Case {
        name: "out16.png",
        args: |i, _, o| vec![s(i), "-o".into(), s(o), "--bit-depth".into(), "16".into()],
    },
    Case {
        name: "sheet.png",
        args: |i, _, o| {
            let ops = "barladian2005,reinhard2002".to_string();
            vec![
                "compare".into(),
                s(i),
                "-o".into(),
                s(o),
                "--operators".into(),
                ops,
            ]
        },
    },
    Case {
        name: "est.csv",
        args: |i, frames, o| sequence(i, frames, "--params-out", o),
    },
    Case {
        name: "plot.png",
        args: |i, frames, o| sequence(i, frames, "--plot", o),
    },
];

/// The size of a complete PNG (decoding every row checks the data and the end).
fn png_size(bytes: &[u8]) -> (u32, u32) {
    let mut r = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .expect("a PNG");
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).expect("complete PNG data");
    r.finish().expect("the PNG ends properly");
    (info.width, info.height)
}

fn run(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .env_remove("CI")
        .output()
        .expect("run hdrtm")
}

#[test]
fn every_output_on_a_full_disk() {
    if !cfg!(target_os = "linux") {
        return skip("needs Linux (tmpfs)");
    }
    let work = tempfile::tempdir().unwrap();
    let Some(mnt) = Mount::new(&work.path().join("mnt")) else {
        return skip("cannot mount a tmpfs (needs root)");
    };
    let inp = input(work.path());
    let frames = work.path().join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    let old = b"the previous output, which must survive".to_vec();
    let mut matrix = Vec::new();
    for case in CASES {
        // The bytes the output has on a roomy disk.
        let roomy = work.path().join(case.name);
        let o = run(&(case.args)(&inp, &frames, &roomy));
        assert!(o.status.success(), "{}: {}", case.name, stderr(&o));
        let want = std::fs::read(&roomy).unwrap();
        let (mut ok, mut refused) = (0, 0);
        for existing in [false, true] {
            for kib in (0..TMPFS_KIB).step_by(STEP_KIB).chain([TMPFS_KIB]) {
                mnt.clear();
                let target = mnt.0.join(case.name);
                if existing {
                    std::fs::write(&target, &old).unwrap();
                }
                mnt.fill(kib);
                let o = run(&(case.args)(&inp, &frames, &target));
                let err = stderr(&o);
                let what = format!("{} at {kib} KiB filled, existing {existing}", case.name);
                let leftovers: Vec<_> = std::fs::read_dir(&mnt.0)
                    .unwrap()
                    .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                    .filter(|n| n.ends_with(".hdrtm-tmp"))
                    .collect();
                assert!(
                    leftovers.is_empty(),
                    "{what}: temporaries left: {leftovers:?}"
                );
                if o.status.success() {
                    let got = std::fs::read(&target).unwrap();
                    if case.name == "sheet.png" {
                        // The sheet shows timings: compare what it is, not its bytes.
                        assert_eq!(png_size(&got), png_size(&want), "{what}: not the sheet");
                    } else {
                        assert!(
                            got == want,
                            "{what}: {} bytes, not the {} expected",
                            got.len(),
                            want.len()
                        );
                    }
                    ok += 1;
                } else {
                    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
                    assert!(
                        err.to_lowercase().contains("no space") && err.contains(case.name),
                        "{what}: the error must name the file and the cause: {err}"
                    );
                    if existing {
                        assert_eq!(std::fs::read(&target).unwrap(), old, "{what}: old output");
                    } else {
                        assert!(!target.exists(), "{what}: a partial output exists");
                    }
                    refused += 1;
                }
            }
        }
        assert!(refused > 0, "{}: the disk never filled up", case.name);
        matrix.push(format!(
            "{} ({} B): {ok} written, {refused} refused",
            case.name,
            want.len()
        ));
    }
    eprintln!("disk-full matrix, {TMPFS_KIB} KiB tmpfs filled every {STEP_KIB} KiB:");
    for m in matrix {
        eprintln!("  {m}");
    }
}
