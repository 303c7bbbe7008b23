//! The testable pieces of the `hdrtm` command line: output naming for batches and sequences,
//! the LDR reader of `hdrtm score` (both fuzzed, see `fuzz/`), inputs with `-` as standard
//! input, and the use of standard output.
#![forbid(unsafe_code)]

pub mod frames;
/// Inputs with `-` as standard input (moved to `hdrtm_pipeline`, which opens every input
/// through it).
pub use hdrtm_pipeline::input;
pub mod ldr;
pub mod outputs;
pub mod stdio;
