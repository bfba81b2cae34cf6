//! The `gaitflow` binary: the command line of [`gaitflow::cli`] with every block kind of this
//! workspace.

fn main() -> std::process::ExitCode {
    gaitflow::cli::main(gaitflow::registry())
}
