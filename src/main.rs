//! The `navfuse` command-line tool (the code is in `navfuse::cli`).

fn main() -> std::process::ExitCode {
    navfuse::cli::main()
}
