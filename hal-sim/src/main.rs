//! `hal-sim`: simulated rover world with device emulators on pseudo-terminals. The
//! command line is [`hal_sim::cli`].

fn main() {
    if let Err(e) = hal_sim::cli::run_from(std::env::args_os()) {
        eprintln!("hal-sim: {e:#}");
        std::process::exit(1);
    }
}
