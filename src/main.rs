//! Thin binary: parse arguments, run, map errors to exit codes (0 ok, 1 runtime, 2 bad input,
//! 3 some sequences failed and the others were scored; a closed stdout ends quietly with 0).

use clap::Parser;

fn main() {
    let cli = rotorcast::cli::Cli::parse();
    if let Err(err) = rotorcast::cli::run(cli) {
        if matches!(err, rotorcast::error::Error::BrokenPipe) {
            return;
        }
        // Every error's message already includes its cause (file, offset, OS error).
        eprintln!("rotorcast: error: {err}");
        std::process::exit(err.exit_code());
    }
}
