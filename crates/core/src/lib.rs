//! The tone mapping operator of Barladian, Voloboi, Galaktionov and Kopylov, "An Effective
//! Tone Mapping Operator for High Dynamic Range Images", *Programming and Computer Software*
//! 31(1), 2005: the revised Tumblin–Rushmeier curve with Reinhard's high-luminance
//! compression, whose scene adaptation and white point are estimated from a sparse grid of
//! about 1 % of the pixels.
//!
//! The crate never opens a file. It works on borrowed rows of linear `f32` RGB or RGBA:
//!
//! 1. Estimation streams: a [`Sampler`] is shown the rows it asks for
//!    ([`Sampler::wants_row`]) and [`Sampler::finish`] returns an [`Estimate`].
//! 2. A [`Mapper`] built from the estimate maps any row to 8- or 16-bit sRGB or to linear
//!    display values ([`Mapper::map_row`]), independently of every other row, so rows can
//!    be mapped in parallel and in any order with identical results.
//!
//! [`estimate`] and [`tonemap`] do both for an image held in memory.
//!
//! Equation numbers refer to the paper; the binding reading of each is the project's
//! `OPERATOR.md` specification.
#![deny(unsafe_code)]
#![warn(missing_docs)]

mod avx512;
pub mod curve;
mod error;
mod estimate;
mod fastmath;
mod image;
mod map;
pub mod memory;
pub mod operators;
mod params;
pub mod resample;
mod simd;
pub mod srgb;
mod supersample;
pub mod temporal;
pub mod tmqi;

pub use error::CoreError;
pub use estimate::{estimate, Estimate, SampleGrid, Sampler};
pub use image::ImageView;
pub use map::{tonemap, Mapped, Mapper, OutputBuf, RowStats, SampleKind};
pub use params::{ParamField, Params, DEFAULT_LUMINANCE_SCALE, PARAM_FIELDS};
pub use simd::{lerp_pow4, running_sums_interleaved, with_simd, SimdWork};
pub use supersample::BlockMean;
