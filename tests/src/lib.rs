//! Shared harness for the workspace's integration tests and benchmarks: what more
//! than one test or bench target needs. Helpers used by the `integration` target
//! alone stay beside its tests.

pub mod nav_world;
