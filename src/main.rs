//! `envscope`: parse the command line and dispatch to [`envscope::cli`].

use clap::Parser;

// Large buffers freed and reallocated across threads stay mapped instead of costing a page
// fault per page and a TLB shootdown each time (see Cargo.toml).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    envscope::process_start();
    envscope::cli::run(envscope::cli::Cli::parse())
}
