use crate::CoreError;

/// A borrowed image of linear `f32` RGB or RGBA pixels, rows `stride` values apart.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    data: &'a [f32],
    width: usize,
    height: usize,
    channels: usize,
    stride: usize,
}

impl<'a> ImageView<'a> {
    /// A tightly packed image: `data.len() == width * height * channels`.
    pub fn new(
        data: &'a [f32],
        width: usize,
        height: usize,
        channels: usize,
    ) -> Result<Self, CoreError> {
        Self::with_stride(data, width, height, channels, width * channels)
    }

    /// An image whose rows start `stride` values apart (`stride >= width * channels`).
    pub fn with_stride(
        data: &'a [f32],
        width: usize,
        height: usize,
        channels: usize,
        stride: usize,
    ) -> Result<Self, CoreError> {
        if channels != 3 && channels != 4 {
            return Err(CoreError::InvalidBuffer(format!(
                "{channels} channels, expected 3 (RGB) or 4 (RGBA)"
            )));
        }
        if width == 0 || height == 0 {
            return Err(CoreError::InvalidBuffer(format!(
                "empty image ({width}×{height})"
            )));
        }
        let row = width
            .checked_mul(channels)
            .ok_or_else(|| CoreError::InvalidBuffer("width × channels overflows".into()))?;
        if stride < row {
            return Err(CoreError::InvalidBuffer(format!(
                "stride {stride} is shorter than a row ({row} values)"
            )));
        }
        let needed = (height - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(row))
            .ok_or_else(|| CoreError::InvalidBuffer("image size overflows".into()))?;
        if data.len() < needed {
            return Err(CoreError::InvalidBuffer(format!(
                "{} values given, {width}×{height}×{channels} with stride {stride} needs {needed}",
                data.len()
            )));
        }
        Ok(ImageView {
            data,
            width,
            height,
            channels,
            stride,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Channels per pixel (3 or 4).
    pub fn channels(&self) -> usize {
        self.channels
    }
    /// Row `y`, `width * channels` values.
    pub fn row(&self, y: usize) -> &'a [f32] {
        let start = y * self.stride;
        &self.data[start..start + self.width * self.channels]
    }

    /// Rows `y0..y1` as one slice when they lie back to back (a packed image), `None` for a
    /// strided view.
    pub fn packed_rows(&self, y0: usize, y1: usize) -> Option<&'a [f32]> {
        let row = self.width * self.channels;
        if self.stride != row || y1 < y0 || y1 > self.height {
            return None;
        }
        Some(&self.data[y0 * row..y1 * row])
    }
}
