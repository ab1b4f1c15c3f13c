//! `envscope`: parse the command line and dispatch to [`envscope::cli`].

use clap::Parser;

fn main() -> std::process::ExitCode {
    envscope::process_start();
    envscope::cli::run(envscope::cli::Cli::parse())
}
