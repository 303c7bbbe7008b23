//! The averaging of every supersampled render: the means of `n × n` blocks of subpixels in
//! linear display values, whichever operator mapped them.

/// Sums of `n × n` blocks, one row of subpixels at a time, in `f64` in row order (so the
/// default operator and the others average alike).
#[derive(Debug, Clone)]
pub struct BlockMean {
    sums: Vec<f64>,
    n: usize,
    c: usize,
    rows: usize,
}

impl BlockMean {
    /// For `width` output pixels of `c` values, each the mean of `n × n` subpixels
    /// (`n` 0 counts as 1).
    pub fn new(width: usize, n: usize, c: usize) -> Self {
        BlockMean {
            sums: vec![0.0; width * c],
            n: n.max(1),
            c,
            rows: 0,
        }
    }

    /// Adds one row of `width · n` subpixels (`c` values each); extra values are ignored.
    pub fn push_row(&mut self, sub: &[f32]) {
        let block = self.n * self.c;
        for (s, px) in self
            .sums
            .chunks_exact_mut(self.c)
            .zip(sub.chunks_exact(block))
        {
            for p in px.chunks_exact(self.c) {
                for (a, &v) in s.iter_mut().zip(p) {
                    *a += f64::from(v);
                }
            }
        }
        self.rows += 1;
    }

    /// Whether the `n` rows of the block row are in.
    pub fn is_full(&self) -> bool {
        self.rows >= self.n
    }

    /// Mean `i` (pixel `i / c`, channel `i % c`) of the rows pushed, as if all `n` were.
    #[inline]
    pub fn mean(&self, i: usize) -> f32 {
        (self.sums[i] * (1.0 / (self.n * self.n) as f64)) as f32
    }

    /// Writes the means into `out` (`width · c` values) and starts the next block row.
    pub fn take(&mut self, out: &mut [f32]) {
        for (i, o) in out.iter_mut().enumerate().take(self.sums.len()) {
            *o = self.mean(i);
        }
        self.sums.fill(0.0);
        self.rows = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn means_of_blocks() {
        // Two output pixels of one channel from 2×2 blocks: (1+2+5+6)/4, (3+4+7+8)/4.
        let mut m = BlockMean::new(2, 2, 1);
        m.push_row(&[1.0, 2.0, 3.0, 4.0]);
        assert!(!m.is_full());
        m.push_row(&[5.0, 6.0, 7.0, 8.0]);
        assert!(m.is_full());
        let mut out = [0f32; 2];
        m.take(&mut out);
        assert_eq!(out, [3.5, 5.5]);
        assert!(!m.is_full());
        m.push_row(&[4.0; 4]);
        m.push_row(&[4.0; 4]);
        m.take(&mut out);
        assert_eq!(out, [4.0, 4.0]);
    }
}
