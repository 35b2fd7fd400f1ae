//! The `rover-fw` binary, built inside the tests package so the integration tests
//! can start it as a process (`CARGO_BIN_EXE_rover-fw-under-test`): the same
//! one-line main as `rover-fw/src/main.rs`.

fn main() -> anyhow::Result<std::process::ExitCode> {
    rover_fw::app::cli::main()
}
