//! `custom-gaitflow`: the whole gaitflow command line (run, check, sweep, replay, test, dot,
//! blocks, echo, ...) with this crate's block kinds added.

fn main() -> std::process::ExitCode {
    gaitflow::cli::main(gaitflow_example_custom_block::registry())
}
