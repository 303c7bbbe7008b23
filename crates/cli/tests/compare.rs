//! `hdrtm compare`: the sheet's size and contents, and the `--score-table` Markdown.

mod common;

use common::{hdrtm, hdrtm_os, read_png, stderr, write_pfm};
use serde_json::Value;
use std::path::Path;

/// A scene over about four decades with texture, `width × height` RGB.
fn scene(width: usize, height: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let base = 10f32.powf(4.0 * x as f32 / width as f32 - 1.0);
            let t = 1.0 + 0.4 * (x as f32 * 0.5).sin() * (y as f32 * 0.3).cos();
            v.extend_from_slice(&[base * t, base * t * 0.9, base * t * 0.7]);
        }
    }
    v
}

struct Sheet {
    width: usize,
    height: usize,
    rgb: Vec<u16>,
}

impl Sheet {
    fn read(path: &Path) -> Self {
        let (width, height, ch, depth, rgb) = read_png(path);
        assert_eq!((ch, depth), (3, 8));
        Sheet { width, height, rgb }
    }

    fn px(&self, x: usize, y: usize) -> [u16; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Pixels of `r` (a JSON rect) darker than mid-grey on every channel: text.
    fn dark_pixels(&self, r: &Value, rows: Option<usize>) -> usize {
        let (x, y, w, h) = rect(r);
        let h = rows.map_or(h, |n| n.min(h));
        (y..y + h)
            .flat_map(|yy| (x..x + w).map(move |xx| (xx, yy)))
            .filter(|&(xx, yy)| self.px(xx, yy).iter().all(|&c| c < 110))
            .count()
    }

    fn distinct_colours(&self, r: &Value) -> usize {
        let (x, y, w, h) = rect(r);
        let mut set = std::collections::HashSet::new();
        for yy in y..y + h {
            for xx in x..x + w {
                set.insert(self.px(xx, yy));
            }
        }
        set.len()
    }
}

fn rect(r: &Value) -> (usize, usize, usize, usize) {
    let g = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k} in {r}")) as usize;
    (g("x"), g("y"), g("width"), g("height"))
}

fn run_json(args: &[&str]) -> Value {
    let o = hdrtm(args);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

#[test]
fn sheet_has_its_panels_labels_legend_and_histogram() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (200, 170);
    let input = dir.path().join("scene.pfm");
    write_pfm(&input, w, h, &scene(w, h));
    let sheet = dir.path().join("sheet.png");
    let j = run_json(&[
        "compare",
        input.to_str().unwrap(),
        "-o",
        sheet.to_str().unwrap(),
        "--operators",
        "barladian2005,reinhard2002",
        "--json",
    ]);
    let s = Sheet::read(&sheet);
    // The PNG is the size the layout says, and holds all of it.
    assert_eq!(
        (s.width, s.height),
        (
            j["sheet"]["width"].as_u64().unwrap() as usize,
            j["sheet"]["height"].as_u64().unwrap() as usize
        )
    );
    assert_eq!(
        j["size"],
        serde_json::json!([w, h]),
        "no downscaling below 640"
    );
    let panels = j["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 2);
    assert_eq!(panels[0]["operator"], "barladian2005");
    assert_eq!(panels[1]["operator"], "reinhard2002");
    for p in panels {
        let (x, y, pw, ph) = rect(&p["image"]);
        assert_eq!((pw, ph), (w, h));
        let (lx, ly, lw, lh) = rect(&p["label"]);
        assert!(
            lx + lw <= s.width && ly + lh <= s.height && x + pw <= s.width && y + ph <= s.height
        );
        // The name line (the first 34 rows) and the rest of the label hold text.
        assert!(s.dark_pixels(&p["label"], Some(34)) > 60, "{p}");
        assert!(s.dark_pixels(&p["label"], None) > 200, "{p}");
    }
    // The default operator is available and scored in [0, 1]; the label shows its name,
    // and its panel is exactly what `hdrtm INPUT -o out.png` writes.
    let b = &panels[0];
    assert_eq!(b["available"], true);
    let q = b["tmqi"]["q"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&q), "{q}");
    assert!(b["params"]["adaptation"].as_f64().unwrap() > 0.0);
    let single = dir.path().join("single.png");
    let o = hdrtm_os([
        input.as_os_str(),
        "-o".as_ref(),
        single.as_os_str(),
        "-q".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, _, _, _, want) = read_png(&single);
    let (x, y, _, _) = rect(&b["image"]);
    let mut max_diff = 0;
    for yy in 0..h {
        for xx in 0..w {
            let got = s.px(x + xx, y + yy);
            for k in 0..3 {
                max_diff = max_diff.max(got[k].abs_diff(want[(yy * w + xx) * 3 + k]));
            }
        }
    }
    assert!(
        max_diff <= 1,
        "panel differs from hdrtm's output by {max_diff}"
    );
    // An operator that is not implemented yet is a labelled panel, not a failure.
    if panels[1]["available"] == false {
        assert!(panels[1]["tmqi"].is_null());
        assert!(panels[1]["error"].as_str().is_some());
    }
    // The false-colour map varies, the legend holds a gradient and its tick labels, the
    // histogram is drawn.
    assert!(s.distinct_colours(&j["luminance_map"]) > 30);
    assert!(s.distinct_colours(&j["legend"]) > 50);
    assert!(s.dark_pixels(&j["legend"], None) > 50);
    assert!(s.dark_pixels(&j["histogram"], None) > 300);
    assert!(s.distinct_colours(&j["histogram"]) > 20);
    let e = &j["estimate"];
    assert!(e["dark_threshold"].as_f64().unwrap() < e["adaptation"].as_f64().unwrap());
}

#[test]
fn big_inputs_are_downscaled_to_fit() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("wide.pfm");
    write_pfm(&input, 960, 330, &scene(960, 330));
    let sheet = dir.path().join("sheet.png");
    let j = run_json(&[
        "compare",
        input.to_str().unwrap(),
        "-o",
        sheet.to_str().unwrap(),
        "--operators",
        "barladian2005",
        "--json",
    ]);
    // 960×330 into 640×640: scale 2/3, 640×220.
    assert_eq!(j["size"], serde_json::json!([640, 220]));
    assert_eq!(j["original_size"], serde_json::json!([960, 330]));
    let (_, _, pw, ph) = rect(&j["panels"][0]["image"]);
    assert_eq!((pw, ph), (640, 220));
    let s = Sheet::read(&sheet);
    assert!(s.width >= 640 + 2 * 20);
}

/// sRGB decode of an 8-bit code.
fn decode(c: u16) -> f64 {
    let v = f64::from(c) / 255.0;
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

#[test]
fn gain_map_panels_show_the_files_map_and_its_hdr_rendition() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (200, 170);
    let input = dir.path().join("scene.pfm");
    let pixels = scene(w, h);
    write_pfm(&input, w, h, &pixels);
    let sheet = dir.path().join("sheet.png");
    let j = run_json(&[
        "compare",
        input.to_str().unwrap(),
        "-o",
        sheet.to_str().unwrap(),
        "--operators",
        "barladian2005",
        "--gain-map",
        "--json",
    ]);
    let panels = j["panels"].as_array().unwrap();
    let kinds: Vec<&str> = panels.iter().map(|p| p["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["operator", "gain-map", "hdr-rendition"]);
    assert_eq!(panels[1]["name"], "gain map");
    assert!(panels[1]["operator"].is_null());
    let s = Sheet::read(&sheet);
    for p in panels {
        assert_eq!(rect(&p["image"]).2, w);
        assert!(s.dark_pixels(&p["label"], None) > 200, "{p}");
    }
    // The metadata is the file's: the same run to a gain-map JPEG reports the same numbers
    // (no downscaling at this size).
    let jpg = dir.path().join("g.jpg");
    let o = hdrtm_os([
        input.as_os_str(),
        "-o".as_ref(),
        jpg.as_os_str(),
        "--gain-map".as_ref(),
        "--json".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let file: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        j["gain_map"], file["gain_map"],
        "the sheet's and the file's metadata"
    );
    let g = &j["gain_map"];
    let headroom = g["headroom"].as_f64().unwrap();
    assert!((1.0..=3.0).contains(&headroom), "{g}");
    assert_eq!(g["capacity_max"], g["headroom"]);

    // Pixel by pixel: where the SDR panel is below the knee (half SDR white), the HDR
    // rendition is the SDR one, shown 2^-headroom times (within 1 level: the map's code
    // step and the 8-bit encodes); where the SDR panel clips to white, the HDR rendition
    // keeps the scene's order of luminance and spreads over many levels.
    let at = |p: &Value, x: usize, y: usize| {
        let (px, py, _, _) = rect(&p["image"]);
        s.px(px + x, py + y)
    };
    let encode = |v: f64| {
        let e = if v <= 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        (e * 255.0).round()
    };
    let scale = (-headroom).exp2();
    let (mut below, mut clipped) = (0, Vec::new());
    for y in 0..h {
        for x in 0..w {
            let sdr = at(&panels[0], x, y);
            let hdr = at(&panels[2], x, y);
            let lum =
                |c: [u16; 3]| 0.2126 * decode(c[0]) + 0.7152 * decode(c[1]) + 0.0722 * decode(c[2]);
            if lum(sdr) < 0.45 {
                for k in 0..3 {
                    let want = encode(decode(sdr[k]) * scale);
                    assert!(
                        (f64::from(hdr[k]) - want).abs() <= 1.0,
                        "({x}, {y}): {hdr:?} against {sdr:?} shown 2^-{headroom}"
                    );
                }
                below += 1;
            } else if sdr[0] == 255 {
                // Red, the scene's largest component, clipped by the SDR rendition.
                let i = (y * w + x) * 3;
                let scene_y = 0.2126 * pixels[i] + 0.7152 * pixels[i + 1] + 0.0722 * pixels[i + 2];
                clipped.push((scene_y, lum(hdr), hdr[0]));
            }
        }
    }
    assert!(below > 5000, "{below} pixels below the knee");
    assert!(clipped.len() > 500, "{} pixels clipped", clipped.len());
    clipped.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Order: no clipped pixel's HDR luminance more than 2 % below that of a darker scene
    // pixel (the panel's 8-bit levels are 0.5–1 % apart here, the map's code step 0.4 %),
    // and the clipped pixels spread over more than 20 levels of red where the SDR
    // rendition has one.
    let mut top: f64 = 0.0;
    for &(_, y, _) in &clipped {
        assert!(y >= 0.98 * top, "order lost: {y} after {top}");
        top = top.max(y);
    }
    let reds: Vec<u16> = clipped.iter().map(|c| c.2).collect();
    let (lo, hi) = (reds.iter().min().unwrap(), reds.iter().max().unwrap());
    assert!(hi - lo > 20, "{lo}..{hi}");
    // Red at or above SDR white shown at the same scale.
    let white = encode(scale);
    assert!(
        reds.iter().all(|&r| f64::from(r) >= white - 1.0),
        "{lo} < {white}"
    );
}

#[test]
fn usage_errors() {
    let o = hdrtm(&["compare", "x.hdr"]);
    assert_eq!(o.status.code(), Some(2), "no -o: {}", stderr(&o));
    let o = hdrtm(&["compare", "x.hdr", "-o", "s.png", "--operators", "nope"]);
    assert_eq!(o.status.code(), Some(2));
    let o = hdrtm(&["compare", "x.hdr", "-o", "s.jpg"]);
    assert_eq!(o.status.code(), Some(2));
    // --hdr-headroom needs --gain-map, and a headroom in range.
    let o = hdrtm(&["compare", "x.hdr", "-o", "s.png", "--hdr-headroom", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = hdrtm(&[
        "compare",
        "x.hdr",
        "-o",
        "s.png",
        "--gain-map",
        "--hdr-headroom",
        "9",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = hdrtm(&[
        "compare",
        "/nonexistent/x.hdr",
        "-o",
        "/tmp/never-written.png",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!Path::new("/tmp/never-written.png").exists());
}

/// Splits a Markdown table row into trimmed cells.
fn cells(line: &str) -> Vec<String> {
    let inner = line
        .trim()
        .strip_prefix('|')
        .unwrap()
        .strip_suffix('|')
        .unwrap();
    inner.split('|').map(|c| c.trim().to_string()).collect()
}

#[test]
fn score_table_has_one_row_per_file_and_the_means() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("set");
    std::fs::create_dir(&data).unwrap();
    write_pfm(&data.join("a.pfm"), 180, 170, &scene(180, 170));
    write_pfm(&data.join("b.pfm"), 170, 200, &scene(170, 200));
    write_pfm(&data.join("tiny.pfm"), 40, 30, &scene(40, 30));
    std::fs::write(data.join("notes.txt"), "not an image").unwrap();
    let table = dir.path().join("table.md");
    let o = hdrtm_os([
        "compare".as_ref(),
        "--score-table".as_ref(),
        data.as_os_str(),
        "-o".as_ref(),
        table.as_os_str(),
        "--operators".as_ref(),
        "barladian2005,tumblin1999".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(&table).unwrap();
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.trim_start().starts_with('|'))
        .collect();
    // Header, separator, three files, the mean.
    assert_eq!(rows.len(), 6, "{md}");
    assert_eq!(cells(rows[0]), ["image", "barladian2005", "tumblin1999"]);
    assert!(cells(rows[1])
        .iter()
        .all(|c| c.chars().all(|ch| matches!(ch, '-' | ':')) && c.contains('-')));
    let names: Vec<String> = rows[2..5].iter().map(|r| cells(r)[0].clone()).collect();
    assert_eq!(names, ["a.pfm", "b.pfm", "tiny.pfm"]);
    let mut qs = Vec::new();
    for r in &rows[2..4] {
        let c = cells(r);
        assert_eq!(c.len(), 3);
        let q: f64 = c[1].parse().unwrap_or_else(|_| panic!("{r}"));
        assert!((0.0..=1.0).contains(&q));
        qs.push(q);
        assert!(c[2] == "n/a" || c[2].parse::<f64>().is_ok());
    }
    // Too small for TMQI: n/a, not a failure.
    assert_eq!(cells(rows[4])[1], "n/a");
    let mean = cells(rows[5]);
    assert_eq!(mean[0], "**mean**");
    let m: f64 = mean[1].split_whitespace().next().unwrap().parse().unwrap();
    assert!(
        (m - (qs[0] + qs[1]) / 2.0).abs() < 1e-4 + 1e-9,
        "{m} vs {qs:?}"
    );
    assert!(mean[1].contains("(2 of 3)"));
}

#[test]
fn sheet_of_a_real_image_shows_every_operator() {
    // memorial.hdr (512×768) from the corpus, else the bundled sample (587×675); fitted into
    // 640×640 they are 427×640 and 557×640.
    let (input, fitted) = match common::corpus_if_present() {
        Some(c) => (c.join("radiance/memorial.hdr"), [427, 640]),
        None => (common::sample(), [557, 640]),
    };
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("sheet.png");
    let o = hdrtm_os([
        "compare".as_ref(),
        input.as_os_str(),
        "-o".as_ref(),
        sheet.as_os_str(),
        "--json".as_ref(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    let panels = j["panels"].as_array().unwrap();
    let names: Vec<&str> = panels
        .iter()
        .map(|p| p["operator"].as_str().unwrap())
        .collect();
    let all: Vec<&str> = hdrtm_core::operators::Operator::ALL
        .iter()
        .map(|o| o.name())
        .collect();
    assert_eq!(names, all);
    assert_eq!(j["size"], serde_json::json!(fitted));
    let q = panels[0]["tmqi"]["q"].as_f64().unwrap();
    assert!(
        q > 0.7 && q <= 1.0,
        "barladian2005 TMQI on {} {q}",
        input.display()
    );
    let s = Sheet::read(&sheet);
    assert_eq!(s.width as u64, j["sheet"]["width"].as_u64().unwrap());
    for p in panels {
        assert!(s.dark_pixels(&p["label"], Some(34)) > 60, "{p}");
    }
}
