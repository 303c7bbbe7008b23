//! Operators as passes over rows, so that a file need not be held in memory: zero or more
//! gathering passes ([`Gather`]: every row pushed, top to bottom, then `finish`), then one
//! mapping pass ([`Emit`]: input rows in, output rows out in order, possibly lagging behind).
//! The in-memory [`super::run`] drives the same passes over an [`ImageView`]
//! ([`run_passes`]), so a streamed result is bit-identical to the in-memory one.
//!
//! Every pass is sequential in its rows, and whatever runs in parallel inside a row computes
//! each value on its own, so results do not depend on the number of threads.

use super::common::{Colour, LumStats, RowMapper};
use crate::{Estimate, ImageView, Sampler};
use rayon::prelude::*;

/// A gathering pass: sees every row once, top to bottom.
pub trait Gather: Send {
    /// Adds the next row, `width × channels` values.
    fn push_row(&mut self, row: &[f32]);
    /// After the last row: the next pass.
    fn finish(self: Box<Self>) -> Pass;
}

/// What comes after a gathering pass.
pub enum Pass {
    /// Another gathering pass over every row.
    Gather(Box<dyn Gather>),
    /// The mapping pass.
    Emit(Box<dyn Emit>),
}

/// The mapping pass: rows are pushed top to bottom and output rows popped in order. An
/// output row may wait for input rows below it (a local operator's window); pushing the
/// last input row (the height is known from the start) makes every remaining row ready,
/// so no separate flush is needed: after the last push, `pop_row` until it returns false.
pub trait Emit: Send {
    /// The parameters used (estimated or set), by name, for reports.
    fn params(&self) -> Vec<(&'static str, f64)>;
    /// Adds the next input row, `width × channels` values.
    fn push_row(&mut self, row: &[f32]);
    /// Writes the next output row (linear display RGB in [0, 1], `3 × width` values) into
    /// `out` and returns true, or returns false if it is not ready yet (or all were popped).
    fn pop_row(&mut self, out: &mut [f32]) -> bool;
}

/// A gathering pass that shows the paper's [`Sampler`] the rows it wants, then makes the next
/// pass from its estimate (the operators that start from the paper's estimation).
pub(crate) struct SampledGather<F> {
    sampler: Sampler,
    channels: usize,
    y: usize,
    make: F,
}

impl<F: FnOnce(Estimate) -> Pass + Send> SampledGather<F> {
    pub(crate) fn new(sampler: Sampler, channels: usize, make: F) -> Self {
        SampledGather {
            sampler,
            channels,
            y: 0,
            make,
        }
    }
}

impl<F: FnOnce(Estimate) -> Pass + Send> Gather for SampledGather<F> {
    fn push_row(&mut self, row: &[f32]) {
        if self.sampler.wants_row(self.y) {
            self.sampler
                .push_row(self.y, row, self.channels)
                .expect("rows of width × channels values, 3 or 4 channels");
        }
        self.y += 1;
    }

    fn finish(self: Box<Self>) -> Pass {
        let s = *self;
        (s.make)(s.sampler.finish())
    }
}

/// Drives `first` and the passes after it over `image` (each pass reads every row), and
/// returns linear display RGB (`height × width × 3`) and the parameters used.
pub fn run_passes(
    first: Box<dyn Gather>,
    image: &ImageView<'_>,
) -> (Vec<f32>, Vec<(&'static str, f64)>) {
    let (w, h) = (image.width(), image.height());
    let mut gather = first;
    let mut emit = loop {
        for y in 0..h {
            gather.push_row(image.row(y));
        }
        match gather.finish() {
            Pass::Gather(g) => gather = g,
            Pass::Emit(e) => break e,
        }
    };
    let mut out = vec![0f32; w * h * 3];
    let mut rows = out.chunks_exact_mut(w * 3);
    let mut next = rows.next();
    for y in 0..h {
        emit.push_row(image.row(y));
        while let Some(o) = next.take() {
            if emit.pop_row(o) {
                next = rows.next();
            } else {
                next = Some(o);
                break;
            }
        }
    }
    assert!(
        next.is_none() || w == 0,
        "an operator's mapping pass held back rows after the last input row"
    );
    (out, emit.params())
}

/// Pixels per parallel task within a row.
const CHUNK: usize = 1024;

/// Maps `row` (`channels` values a pixel) into `out` (3 a pixel) with `f(pixel, out)`,
/// chunks of pixels in parallel.
pub(crate) fn par_pixels<F>(row: &[f32], channels: usize, out: &mut [f32], f: F)
where
    F: Fn(usize, &[f32], &mut [f32]) + Sync,
{
    out.par_chunks_mut(CHUNK * 3)
        .zip(row.par_chunks(CHUNK * channels))
        .enumerate()
        .for_each(|(i, (o, r))| {
            for (j, (px, d)) in r
                .chunks_exact(channels)
                .zip(o.chunks_exact_mut(3))
                .enumerate()
            {
                f(i * CHUNK + j, px, d);
            }
        });
}

/// Pass 1 of a global operator: [`LumStats`] over every pixel, then `make` builds the row
/// mapper and its parameters.
pub(crate) struct StatsGather<F> {
    stats: LumStats,
    colour: Colour,
    channels: usize,
    make: F,
}

impl<F> StatsGather<F>
where
    F: FnOnce(&LumStats) -> (Box<dyn RowMapper + Send>, Vec<(&'static str, f64)>) + Send + 'static,
{
    pub(crate) fn new(colour: Colour, delta: f64, channels: usize, make: F) -> Self {
        StatsGather {
            stats: LumStats::new(delta),
            colour,
            channels,
            make,
        }
    }
}

impl<F> Gather for StatsGather<F>
where
    F: FnOnce(&LumStats) -> (Box<dyn RowMapper + Send>, Vec<(&'static str, f64)>) + Send + 'static,
{
    fn push_row(&mut self, row: &[f32]) {
        self.stats.push_row(row, self.channels, &self.colour);
    }

    fn finish(self: Box<Self>) -> Pass {
        let (mapper, params) = (self.make)(&self.stats);
        Pass::Emit(Box::new(RowEmit::new(mapper, params, self.channels)))
    }
}

/// The one row an emitter without lag holds between `push_row` and `pop_row`.
#[derive(Default)]
pub(crate) struct PendingRow {
    row: Vec<f32>,
    pending: bool,
}

impl PendingRow {
    /// Holds a copy of `row`; the previous one must have been taken.
    pub(crate) fn push(&mut self, row: &[f32]) {
        assert!(
            !self.pending,
            "a row was pushed before the last one was popped"
        );
        self.row.clear();
        self.row.extend_from_slice(row);
        self.pending = true;
    }

    /// The row pushed last, once.
    pub(crate) fn take(&mut self) -> Option<&[f32]> {
        std::mem::take(&mut self.pending).then_some(self.row.as_slice())
    }
}

/// The mapping pass of a global operator: each row on its own, no lag.
pub(crate) struct RowEmit {
    mapper: Box<dyn RowMapper + Send>,
    params: Vec<(&'static str, f64)>,
    channels: usize,
    row: PendingRow,
}

impl RowEmit {
    pub(crate) fn new(
        mapper: Box<dyn RowMapper + Send>,
        params: Vec<(&'static str, f64)>,
        channels: usize,
    ) -> Self {
        RowEmit {
            mapper,
            params,
            channels,
            row: PendingRow::default(),
        }
    }
}

impl Emit for RowEmit {
    fn params(&self) -> Vec<(&'static str, f64)> {
        self.params.clone()
    }

    fn push_row(&mut self, row: &[f32]) {
        self.row.push(row);
    }

    fn pop_row(&mut self, out: &mut [f32]) -> bool {
        let Some(row) = self.row.take() else {
            return false;
        };
        let m = &*self.mapper;
        let colour = *m.colour();
        par_pixels(row, self.channels, out, |_, px, o| {
            colour.write(px, m.display_luminance(colour.world(px)), o);
        });
        true
    }
}
