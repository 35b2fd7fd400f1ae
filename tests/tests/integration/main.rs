//! Integration tests.
mod drivers_check;
mod drivers_counter;
mod drivers_faults;
mod drivers_gx1;
mod drivers_harness;
mod drivers_sv203;
mod executive_harness;
mod executive_links;
mod executive_missions;
mod executive_serial;
mod executive_stall;
mod executive_tool_help;
mod hal_sim_serialport;
mod nav_drive;
mod nav_world;
mod rover_agent;
mod rover_agent_unplugged_line;
