//! Integration tests.
mod nav_world;
mod nav_world_harness;
mod hal_sim_serialport;
