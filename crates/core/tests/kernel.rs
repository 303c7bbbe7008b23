//! The fast row kernel against the `f64` specification, and the operator's invariants.

use hdrtm_core::{estimate, tonemap, ImageView, Mapped, Mapper, OutputBuf, Params, SampleKind};
use proptest::prelude::*;

/// A deterministic pseudo-random HDR image: log-uniform luminances over `decades`, random
/// chroma, a few exact zeros.
fn scene(width: usize, height: usize, seed: u64, decades: f32) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut v = Vec::with_capacity(width * height * 3);
    for _ in 0..width * height {
        let l = 10f32.powf(decades * next() - decades / 2.0);
        let zero = next() < 0.02;
        for _ in 0..3 {
            v.push(if zero { 0.0 } else { l * (0.2 + next()) });
        }
    }
    v
}

fn mapper_for(data: &[f32], w: usize, h: usize, p: &Params) -> Mapper {
    let e = estimate(&ImageView::new(data, w, h, 3).unwrap(), p, None).unwrap();
    Mapper::new(&e, p).unwrap()
}

#[test]
fn fast_u8_within_one_level_of_reference_all_widths() {
    // Widths 1..=200 cover rows shorter than a chunk (64), exact multiples and every tail.
    for (seed, decades, sat) in [
        (1u64, 6.0f32, 1.0f64),
        (2, 10.0, 0.6),
        (3, 2.0, 1.4),
        (4, 14.0, 0.0),
    ] {
        let p = Params {
            saturation: sat,
            ..Params::default()
        };
        let data = scene(200, 8, seed, decades);
        let m = mapper_for(&data, 200, 8, &p);
        for width in 1..=200usize {
            let src = &data[..width * 3];
            let mut fast = vec![0u8; width * 3];
            let mut slow = vec![0u8; width * 3];
            m.map_row(src, 3, OutputBuf::U8(&mut fast), 3).unwrap();
            m.map_row_reference(src, 3, OutputBuf::U8(&mut slow), 3)
                .unwrap();
            for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                assert!(
                    (*a as i32 - *b as i32).abs() <= 1,
                    "seed {seed} width {width} sample {i}: fast {a} reference {b} (src {:?})",
                    &src[i / 3 * 3..i / 3 * 3 + 3]
                );
            }
        }
    }
}

#[test]
fn fast_u16_and_f32_close_to_reference() {
    let p = Params::default();
    let data = scene(333, 3, 9, 8.0);
    let m = mapper_for(&data, 333, 3, &p);
    let mut fast = vec![0u16; 999];
    let mut slow = vec![0u16; 999];
    m.map_row(&data[..999], 3, OutputBuf::U16(&mut fast), 3)
        .unwrap();
    m.map_row_reference(&data[..999], 3, OutputBuf::U16(&mut slow), 3)
        .unwrap();
    // 16-bit: the f32 kernel's relative error (~1e-5 worst) times the encode slope.
    let worst = fast
        .iter()
        .zip(&slow)
        .map(|(a, b)| (*a as i32 - *b as i32).abs())
        .max()
        .unwrap();
    assert!(worst <= 64, "worst 16-bit difference {worst}");
    let mut f = vec![0f32; 999];
    let mut r = vec![0f32; 999];
    m.map_row(&data[..999], 3, OutputBuf::F32(&mut f), 3)
        .unwrap();
    m.map_row_reference(&data[..999], 3, OutputBuf::F32(&mut r), 3)
        .unwrap();
    let worst = f
        .iter()
        .zip(&r)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(worst < 2e-5, "worst linear difference {worst}");
}

#[test]
fn alpha_passes_through_and_is_added() {
    let p = Params::default();
    let rgba = [
        1.0f32,
        0.5,
        0.25,
        0.5,
        0.0,
        0.0,
        0.0,
        2.0,
        3.0,
        3.0,
        3.0,
        f32::NAN,
    ];
    let m = mapper_for(&[1.0, 0.5, 0.25], 1, 1, &p);
    let mut out = [0u8; 12];
    m.map_row(&rgba, 4, OutputBuf::U8(&mut out), 4).unwrap();
    assert_eq!([out[3], out[7], out[11]], [128, 255, 0]);
    let mut out3 = [0u8; 4];
    m.map_row(&[1.0, 0.5, 0.25], 3, OutputBuf::U8(&mut out3), 4)
        .unwrap();
    assert_eq!(out3[3], 255);
    // Black maps to black.
    assert_eq!(&out[4..7], &[0, 0, 0]);
}

#[test]
fn row_length_mismatch_is_an_error_not_a_panic() {
    let m = mapper_for(&[1.0, 1.0, 1.0], 1, 1, &Params::default());
    let mut out = [0u8; 5];
    assert!(m.map_row(&[1.0; 6], 3, OutputBuf::U8(&mut out), 3).is_err());
    assert!(m.map_row(&[1.0; 6], 5, OutputBuf::U8(&mut out), 3).is_err());
}

#[test]
fn identical_results_for_any_thread_count() {
    let (w, h) = (257, 191);
    let data = scene(w, h, 42, 9.0);
    let view = ImageView::new(&data, w, h, 3).unwrap();
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| tonemap(&view, &Params::default(), None, SampleKind::U8, 3).unwrap())
    };
    let one = run(1);
    for t in [2, 3, 8] {
        assert_eq!(run(t), one, "{t} threads");
    }
}

#[test]
fn tonemap_matches_row_by_row_mapping() {
    let (w, h) = (70, 33);
    let data = scene(w, h, 5, 7.0);
    let view = ImageView::new(&data, w, h, 3).unwrap();
    let (est, _, out) = tonemap(&view, &Params::default(), None, SampleKind::U8, 3).unwrap();
    let m = Mapper::new(&est, &Params::default()).unwrap();
    let Mapped::U8(out) = out else { panic!() };
    for y in 0..h {
        let mut row = vec![0u8; w * 3];
        m.map_row(view.row(y), 3, OutputBuf::U8(&mut row), 3)
            .unwrap();
        assert_eq!(&out[y * w * 3..(y + 1) * w * 3], &row[..]);
    }
}

#[test]
fn strided_view_maps_like_packed() {
    let (w, h) = (9, 4);
    let data = scene(w, h, 11, 5.0);
    let mut padded = vec![f32::NAN; (w * 3 + 5) * h];
    for y in 0..h {
        padded[y * (w * 3 + 5)..y * (w * 3 + 5) + w * 3]
            .copy_from_slice(&data[y * w * 3..(y + 1) * w * 3]);
    }
    let a = tonemap(
        &ImageView::new(&data, w, h, 3).unwrap(),
        &Params::default(),
        None,
        SampleKind::U8,
        3,
    )
    .unwrap();
    let b = tonemap(
        &ImageView::with_stride(&padded, w, h, 3, w * 3 + 5).unwrap(),
        &Params::default(),
        None,
        SampleKind::U8,
        3,
    )
    .unwrap();
    assert_eq!(a, b);
}

fn component() -> impl Strategy<Value = f32> {
    prop_oneof![
        8 => (-30f32..30f32).prop_map(|e| 10f32.powf(e / 3.0)),
        1 => Just(0.0f32),
        1 => prop::num::f32::ANY,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn output_finite_and_in_range_for_any_input(
        px in prop::collection::vec(component(), 3..300),
        sat in 0f64..3.0,
        lda in 1f64..100.0,
        cmax in 1f64..1000.0,
    ) {
        let n = px.len() / 3;
        let px = &px[..n * 3];
        let p = Params { saturation: sat, display_adaptation: lda, max_contrast: cmax, ..Params::default() };
        let view = ImageView::new(px, n, 1, 3).unwrap();
        let (est, stats, out) = tonemap(&view, &p, None, SampleKind::F32, 3).unwrap();
        prop_assert!(est.adaptation.is_finite() && est.adaptation > 0.0);
        let Mapped::F32(out) = out else { unreachable!() };
        for v in out {
            prop_assert!(v.is_finite() && (0.0..=1.0).contains(&v), "{v}");
        }
        let nonfinite = px.chunks(3).filter(|c| c.iter().any(|v| !v.is_finite())).count() as u64;
        prop_assert_eq!(stats.nonfinite, nonfinite);
    }

    #[test]
    fn display_luminance_is_monotone(a in -6f64..7.0, b in -6f64..7.0, lwa in -3f64..5.0) {
        let p = Params::default();
        let e = estimate(&ImageView::new(&[1.0, 1.0, 1.0], 1, 1, 3).unwrap(), &Params { adaptation: Some(10f64.powf(lwa)), ..p.clone() }, None).unwrap();
        let m = Mapper::new(&e, &p).unwrap();
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        prop_assert!(m.display_luminance(10f64.powf(lo)) <= m.display_luminance(10f64.powf(hi)));
    }

    #[test]
    fn grey_pixels_map_monotonically_through_the_fast_path(levels in prop::collection::vec(-5f32..5.0, 2..64)) {
        let mut lv: Vec<f32> = levels.iter().map(|e| 10f32.powf(*e)).collect();
        lv.sort_by(f32::total_cmp);
        let row: Vec<f32> = lv.iter().flat_map(|&l| [l, l, l]).collect();
        let m = mapper_for(&row, lv.len(), 1, &Params::default());
        let mut out = vec![0u8; row.len()];
        m.map_row(&row, 3, OutputBuf::U8(&mut out), 3).unwrap();
        for w in out.chunks(3).collect::<Vec<_>>().windows(2) {
            prop_assert!(w[0][1] <= w[1][1]);
        }
    }
}
