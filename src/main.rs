//! The `flexmc` command (see `cli/`, one file per subcommand).

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
