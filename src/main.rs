//! The `strahl` binary: parse, dispatch, print errors.

use clap::Parser;

fn main() {
    let cli = strahl::cli::Cli::parse();
    match strahl::cli::run(cli) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("strahl: error: {e}");
            std::process::exit(2);
        }
    }
}
