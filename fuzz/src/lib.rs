//! Fuzz target bodies beyond the protocol: the loaders of every file an operator
//! writes and the parsers of what the devices send. Each takes arbitrary bytes, must
//! never panic or hang, and checks an invariant where one means something (a loaded
//! config passes its own validation and works where it is used; a frame delivered
//! has the right checksum; a reply parses to what the device said).
//!
//! The libFuzzer binaries in `fuzz_targets/` call these functions; `tests/seeds.rs`
//! runs them over the checked-in seeds in `seeds/<target>/` and over truncations and
//! byte flips of those seeds, so `cargo test` exercises them without libFuzzer.

mod gx1;
mod mission;
mod rover_config;
mod scenario;
mod sv203;
mod world;

pub use gx1::gx1_stream;
pub use mission::mission;
pub use rover_config::rover_config;
pub use scenario::{scenario_json, scenario_toml};
pub use sv203::sv203_reply;
pub use world::world;

/// One fuzz target: its name (its binary and its seed folder) and its body.
pub type Target = (&'static str, fn(&[u8]));

/// Every target, by name.
pub const TARGETS: [Target; 7] = [
    ("scenario_toml", scenario_toml),
    ("scenario_json", scenario_json),
    ("mission", mission),
    ("rover_config", rover_config),
    ("world", world),
    ("gx1_stream", gx1_stream),
    ("sv203_reply", sv203_reply),
];
