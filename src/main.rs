//! The `snowkey` binary: parse arguments, call the library, map errors to exit codes.

use clap::Parser;

mod cli;

fn main() -> std::process::ExitCode {
    // Like other Unix tools, stop quietly when the reader of stdout goes away
    // (`snowkey inspect --json ... | head`) instead of panicking on the failed print.
    #[cfg(unix)]
    // SAFETY: restores the default action of one signal at start-up, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
