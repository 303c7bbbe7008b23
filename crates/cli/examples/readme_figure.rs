//! Makes the README's before/after figure: the linear image exposed so that its log-mean
//! luminance maps to 18 % grey (clipped), beside hdrtm's default result.
//!
//! `cargo run --release -p hdrtm-cli --example readme_figure -- data/sample.exr docs/before-after.png`

use hdrtm_core::{srgb, tonemap, ImageView, Mapped, Params, SampleKind};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [input, output] = &args[..] else {
        return Err("usage: readme_figure INPUT OUTPUT.png".into());
    };
    let (info, data) = hdrtm_io::read_image(input, &Default::default())?;
    let (w, h, c) = (info.width, info.height, info.channels);
    let view = ImageView::new(&data, w, h, c)?;
    let (_, _, mapped) = tonemap(
        &view,
        &Params::default(),
        info.luminance_scale,
        SampleKind::U8,
        3,
    )?;
    let Mapped::U8(after) = mapped else {
        unreachable!()
    };

    let lum = |p: &[f32]| {
        f64::from(0.252 * p[0].max(0.0) + 0.664 * p[1].max(0.0) + 0.084 * p[2].max(0.0))
    };
    let log_mean =
        (data.chunks(c).map(|p| (lum(p) + 1e-9).ln()).sum::<f64>() / (w * h) as f64).exp();
    let exposure = 0.18 / log_mean;
    let gap = 8;
    let width = 2 * w + gap;
    let mut writer = hdrtm_io::create_writer(output, width, h, 3, &Default::default())?;
    let mut row = vec![255u8; width * 3];
    for y in 0..h {
        for x in 0..w {
            let p = &data[(y * w + x) * c..(y * w + x) * c + 3];
            for k in 0..3 {
                let v = f64::from(p[k]) * exposure;
                row[x * 3 + k] = srgb::encode_u8(if v.is_finite() {
                    v.clamp(0.0, 1.0)
                } else {
                    0.0
                });
            }
        }
        row[(w + gap) * 3..].copy_from_slice(&after[y * w * 3..(y + 1) * w * 3]);
        writer.write_row(hdrtm_io::Row::U8(&row))?;
    }
    writer.finish()?;
    Ok(())
}
