//! The `graspd` command line: thin — parse flags, call the library.
use std::process::ExitCode;

fn main() -> ExitCode {
    graspd::cli::main()
}
