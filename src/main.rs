//! The `strahl` binary: parse, dispatch, print errors.

use clap::Parser;

fn main() {
    default_sigpipe();
    let cli = strahl::cli::Cli::parse();
    match strahl::cli::run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("strahl: error: {e}");
            std::process::exit(2);
        }
    }
}

/// The default action for SIGPIPE, as other command-line tools have: the
/// Rust runtime ignores the signal, so that a write to a closed pipe
/// (`strahl imgdiff A B | head -1`) made `println!` panic; now the process
/// ends quietly, as the reader asked.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to SIG_DFL, before any thread
    // is started; no handler runs Rust code.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
