//! `rover-fw`: the rover's onboard firmware. The commands are in `rover_fw::app`.

fn main() -> anyhow::Result<std::process::ExitCode> {
    rover_fw::app::cli::main()
}
