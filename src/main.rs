//! The `mocap` binary: the command line lives in [`cli`]; the work in the `mocap` library.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
