//! The testable pieces of the `hdrtm` command line: output naming for batches and sequences,
//! the LDR reader of `hdrtm score` (both fuzzed, see `fuzz/`), inputs with `-` as standard
//! input, and the use of standard output.
#![forbid(unsafe_code)]

pub mod frames;
pub mod input;
pub mod ldr;
pub mod outputs;
pub mod stdio;
