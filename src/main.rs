//! Thin binary: parse arguments, run, map errors to exit codes (0 ok, 1 runtime, 2 bad input).

use clap::Parser;

fn main() {
    let cli = rotorcast::cli::Cli::parse();
    match rotorcast::cli::run(cli) {
        Ok(()) => {}
        Err(err) => {
            eprintln!("rotorcast: error: {err}");
            let mut source = std::error::Error::source(&err);
            while let Some(s) = source {
                eprintln!("  caused by: {s}");
                source = s.source();
            }
            std::process::exit(err.exit_code());
        }
    }
}
