//! The testable pieces of the `hdrtm` command line that need no files: output naming for
//! batches and sequences, and the LDR reader of `hdrtm score` (both fuzzed, see `fuzz/`).
#![forbid(unsafe_code)]

pub mod frames;
pub mod ldr;
pub mod outputs;
