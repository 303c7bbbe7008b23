//! The testable pieces of the `hdrtm` command line that need no files: output naming for
//! batches and sequences (also fuzzed, see `fuzz/`), and the use of standard output.
#![forbid(unsafe_code)]

pub mod frames;
pub mod input;
pub mod outputs;
pub mod stdio;
