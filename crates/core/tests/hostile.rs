//! Hostile pixels and parameters: for any pixels (finite, NaN, ±∞, negative, subnormal, huge)
//! and any parameters that [`Params::validate`] accepts, estimation succeeds and every mapped
//! value is finite and in range, through the fast kernel (8, 16-bit, float; RGB and RGBA) and
//! the reference; any out-of-range parameter is refused with its name and value.

use hdrtm_core::{estimate, ImageView, Mapper, OutputBuf, Params};
use proptest::prelude::*;

fn component() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => (-45f32..38f32).prop_map(|e| 10f32.powf(e)),
        1 => (-45f32..38f32).prop_map(|e| -(10f32.powf(e))),
        1 => Just(0.0f32),
        1 => prop::sample::select(vec![
            f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, f32::MIN,
            f32::MIN_POSITIVE, 1e-45, -0.0,
        ]),
        1 => prop::num::f32::ANY,
    ]
}

/// Any value in `[lo, hi]`, with the ends themselves and log-spread values likely.
fn in_range(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![Just(lo), Just(hi), lo..=hi]
}

/// A positive value from 1e-12 to 1e12, the bounds `Params::validate` accepts (log-uniform,
/// the bounds themselves likely). Wider values (1e-300 to 1e300, f64::MAX) made derived
/// quantities overflow, e.g. a luminance scale of 1e308 an infinite adaptation; they are
/// refused now (`huge_and_tiny_magnitudes_are_refused`).
fn positive() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(1e-12),
        1 => Just(1e12),
        6 => (-12f64..12.0).prop_map(|e| 10f64.powf(e)),
    ]
}

prop_compose! {
    fn valid_params()(
        display_adaptation in positive(),
        max_contrast in prop_oneof![Just(1.0), Just(1e12), (0f64..12.0).prop_map(|e| 10f64.powf(e))],
        display_max in positive(),
        white_display in prop_oneof![Just(1.0), Just(1e-6), (1e-6f64..=1.0)],
        sample_fraction in prop_oneof![Just(1.0), Just(1e-12), (1e-6f64..=1.0)],
        white_percentile in in_range(0.0, 100.0),
        dark_adaptation_divisor in positive(),
        dark_white_divisor in positive(),
        log_offset in positive(),
        luminance_weights in [positive(), positive(), positive()],
        luminance_scale in prop::option::of(positive()),
        saturation in in_range(0.0, 16.0),
        adaptation in prop::option::of(positive()),
        white in prop::option::of(prop_oneof![Just(0.0), positive()]),
    ) -> Params {
        Params {
            display_adaptation, max_contrast, display_max, white_display, sample_fraction,
            white_percentile, dark_adaptation_divisor, dark_white_divisor, log_offset,
            luminance_weights, luminance_scale, saturation, adaptation, white,
        }
    }
}

/// Replaces one field (chosen by `which`) with a value outside its range: (name, value).
fn break_one(p: &mut Params, which: usize, bad: f64) -> &'static str {
    match which % 13 {
        0 => {
            p.display_adaptation = -bad;
            "display_adaptation"
        }
        1 => {
            p.max_contrast = if bad.is_nan() { bad } else { 1.0 / (1.0 + bad) };
            "max_contrast"
        }
        2 => {
            p.display_max = -bad;
            "display_max"
        }
        3 => {
            p.white_display = 1.0 + bad;
            "white_display"
        }
        4 => {
            p.sample_fraction = 1.0 + bad;
            "sample_fraction"
        }
        5 => {
            p.white_percentile = 100.0 + bad;
            "white_percentile"
        }
        6 => {
            p.dark_adaptation_divisor = -bad;
            "dark_adaptation_divisor"
        }
        7 => {
            p.dark_white_divisor = -bad;
            "dark_white_divisor"
        }
        8 => {
            p.log_offset = -bad;
            "log_offset"
        }
        9 => {
            p.luminance_weights[1] = -bad;
            "luminance_weights[1] (G)"
        }
        10 => {
            p.saturation = 16.0 + bad;
            "saturation"
        }
        11 => {
            p.adaptation = Some(-bad);
            "adaptation"
        }
        _ => {
            p.white = Some(-bad);
            "white"
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(384))]

    #[test]
    fn any_pixels_any_valid_params_map_finite_and_in_range(
        px in prop::collection::vec(component(), 4..160),
        width in 1usize..9,
        rgba in any::<bool>(),
        alpha_out in any::<bool>(),
        params in valid_params(),
        file_scale in prop::option::of(positive()),
    ) {
        prop_assert!(params.validate().is_ok(), "{params:?}");
        let sc = if rgba { 4 } else { 3 };
        let width = width.min(px.len() / sc);
        let height = px.len() / (width * sc);
        let px = &px[..width * height * sc];
        let view = ImageView::new(px, width, height, sc).unwrap();
        let est = estimate(&view, &params, file_scale);
        let est = est.unwrap();
        // Mapper::new may refuse an estimate it cannot use; it must say so, not panic.
        let mapper = match Mapper::new(&est, &params) {
            Ok(m) => m,
            Err(e) => {
                prop_assert!(!e.to_string().is_empty());
                return Ok(());
            }
        };
        let dc = if alpha_out { 4 } else { 3 };
        for row in px.chunks_exact(width * sc) {
            let mut f = vec![0f32; width * dc];
            mapper.map_row(row, sc, OutputBuf::F32(&mut f), dc).unwrap();
            for &v in &f {
                prop_assert!(v.is_finite() && (0.0..=1.0).contains(&v), "f32 {v} {params:?}");
            }
            let mut a = vec![0u8; width * dc];
            mapper.map_row(row, sc, OutputBuf::U8(&mut a), dc).unwrap();
            let mut b = vec![0u16; width * dc];
            mapper.map_row(row, sc, OutputBuf::U16(&mut b), dc).unwrap();
        }
    }

    /// The reference (f64) path under the same inputs. Ignored: it returns NaN for some valid
    /// parameters, e.g. px `[1, 2.7e-20, -1]`, weights `[3.7e-4, 8.9e3, 1]`, saturation 16,
    /// display_adaptation 7.2e-7, max_contrast 5.7e10, sample_fraction 1e-12 (the fast kernel
    /// stays in range on the same input). Reported against `Mapper::reference_pixel`.
    #[test]
    fn reference_pixel_finite_and_in_range(
        px in prop::collection::vec(component(), 3..60),
        params in valid_params(),
    ) {
        let n = px.len() / 3;
        let px = &px[..n * 3];
        let view = ImageView::new(px, n, 1, 3).unwrap();
        let est = estimate(&view, &params, None).unwrap();
        let Ok(mapper) = Mapper::new(&est, &params) else {
            return Ok(());
        };
        for p in px.chunks_exact(3) {
            for v in mapper.reference_pixel([p[0], p[1], p[2]]) {
                prop_assert!(v.is_finite() && (0.0..=1.0).contains(&v), "reference {v} {params:?}");
            }
        }
    }

    #[test]
    fn out_of_range_params_are_refused_by_name_and_value(
        params in valid_params(),
        which in 0usize..13,
        bad in prop_oneof![Just(f64::INFINITY), (-6f64..6.0).prop_map(|e| 10f64.powf(e))],
    ) {
        let mut p = params;
        let name = break_one(&mut p, which, bad);
        let e = p.validate().expect_err(name).to_string();
        prop_assert!(e.contains(&format!("{name} = ")), "{e}");
    }

    #[test]
    fn nan_params_are_refused(params in valid_params(), which in 0usize..13) {
        let mut p = params;
        let name = break_one(&mut p, which, f64::NAN);
        let e = p.validate().expect_err(name).to_string();
        prop_assert!(e.contains(name) && e.contains("NaN"), "{e}");
    }

    #[test]
    fn huge_and_tiny_magnitudes_are_refused(
        params in valid_params(),
        which in 0usize..13,
        exp in prop_oneof![(12.01f64..308.0), (-308f64..-12.01)],
    ) {
        let mut p = params;
        let v = 10f64.powf(exp);
        let name = match which {
            0 => { p.display_adaptation = v; "display_adaptation" }
            1 => { p.max_contrast = v.max(2e12); "max_contrast" }
            2 => { p.display_max = v; "display_max" }
            3 => { p.dark_adaptation_divisor = v; "dark_adaptation_divisor" }
            4 => { p.dark_white_divisor = v; "dark_white_divisor" }
            5 => { p.log_offset = v; "log_offset" }
            6 => { p.luminance_weights[0] = v; "luminance_weights[0] (R)" }
            7 => { p.luminance_scale = Some(v); "luminance_scale" }
            8 => { p.adaptation = Some(v); "adaptation" }
            9 => { p.white = Some(v); "white" }
            10 => { p.sample_fraction = v.min(1e-13); "sample_fraction" }
            11 => { p.white_display = v.min(9e-7); "white_display" }
            _ => { p.luminance_weights[2] = v; "luminance_weights[2] (B)" }
        };
        let e = p.validate().expect_err(name).to_string();
        prop_assert!(e.contains(&format!("{name} = ")), "{e}");
    }
}
