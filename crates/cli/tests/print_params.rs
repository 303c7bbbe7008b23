//! `--print-params`, `-v` and `--json` say the same thing about how the input was read, and
//! the table explains a white `W = ∞` (the bundled sample has one).

mod common;
use common::*;

/// `(the table's "how", -v's "how", --json's streamed)` for `data/sample.exr` with `args`.
fn how(args: &[&str]) -> (String, String, bool) {
    let sample = sample();
    let mut a: Vec<&std::ffi::OsStr> = vec![sample.as_os_str()];
    a.extend(args.iter().map(std::ffi::OsStr::new));
    a.extend(["--print-params", "-v"].map(std::ffi::OsStr::new));
    let o = hdrtm_os(&a);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    let table = err.lines().next().unwrap();
    let table_how = table
        .split_once("OpenEXR, ")
        .unwrap_or_else(|| panic!("{table}"))
        .1;
    let v = err
        .lines()
        .find(|l| l.contains(": OpenEXR, "))
        .unwrap_or_else(|| panic!("no -v line in\n{err}"));
    let v_how = v.split_once("OpenEXR, ").unwrap().1;
    let v_how = &v_how[..v_how.rfind(" in ").unwrap()];

    let mut a: Vec<&std::ffi::OsStr> = vec![sample.as_os_str()];
    a.extend(args.iter().map(std::ffi::OsStr::new));
    a.push("--json".as_ref());
    let o = hdrtm_os(&a);
    assert!(o.status.success(), "{args:?} --json: {}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let streamed = j["streamed"]
        .as_bool()
        .unwrap_or_else(|| panic!("no streamed in {j}"));
    (table_how.to_string(), v_how.to_string(), streamed)
}

#[test]
fn print_params_and_verbose_agree_on_streaming() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.png");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&[], "streamed in one pass"),
        (&["-o", out], "decoded into memory"),
        (
            &["-o", out, "--streaming", "always"],
            "streamed in two passes",
        ),
        (&["-o", out, "--streaming", "never"], "decoded into memory"),
        (
            &["-o", out, "--operator", "fattal2002"],
            "decoded into memory",
        ),
    ];
    for (args, want) in cases {
        let (table, verbose, streamed) = how(args);
        assert_eq!(table, verbose, "{args:?}");
        assert_eq!(table, want, "{args:?}");
        assert_eq!(streamed, want.starts_with("streamed"), "{args:?}");
    }
}

#[test]
fn an_infinite_white_is_explained_with_what_it_reaches() {
    let o = hdrtm_os([sample().as_os_str(), "--print-params".as_ref()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let field = |key: &str| {
        let l = err
            .lines()
            .find(|l| l.trim_start().starts_with(key))
            .unwrap_or_else(|| panic!("no {key} in\n{err}"));
        l.trim_start()[key.len()..].trim().to_string()
    };
    let t: f64 = field("T(Lwhite0)")
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // The sample's initial white is above 0.98/(1 − 0.98) = 49 display units.
    assert!(t > 49.0, "{t}");
    let w = field("Reinhard white W");
    assert!(w.starts_with("∞ (no finite W"), "{w}");
    assert!(w.contains("= 49)"), "{w}");
    let reached: f64 = w.rsplit("= ").next().unwrap().parse().unwrap();
    assert!((reached - t / (1.0 + t)).abs() < 1e-5, "{w} vs T = {t}");
    assert!(reached > 0.98, "{w}");
}
