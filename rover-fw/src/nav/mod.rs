//! The navigation algorithms of thesis chapter 6, one per file: plain structs with
//! a `step` method and no knowledge of threads, serial ports or the clock. The
//! loops that run them are in [`crate::runtime`], their settings in
//! [`crate::config::nav`].
//!
//! | thesis | algorithm | module |
//! |---|---|---|
//! | 6.4, eq. 6.25, table 6.1 | the pose (x, y, heading) in the start frame | [`pose`] |
//! | 6.4.1, eqs. 6.22 and 6.27 | first-order low-pass filter | [`filter`] |
//! | 6.4.1, eqs. 6.22-6.24, fig. 6.18 | heading from the gyro rate or the stabilised yaw | [`heading`] |
//! | 6.4.2, eq. 6.25 | dead reckoning from the wheel encoders | [`dead_reckoning`] |
//! | 6.4.2 (not in the thesis) | encoders that stopped counting while driven | [`encoder_stall`] |
//! | 6.5.1 | the radius of turn as steering angles and wheel ratios (Ackermann) | [`ackermann`] |
//! | 6.5.1, fig. 6.19 | position control: tangent circle, radius by bisection | [`position_control`] |
//! | 6.5.2-6.5.3, eqs. 6.27-6.28, figs. 6.21-6.22 | speed control onto the servo levels | [`speed_control`] |
//! | 6.6.2, fig. 6.24 | goal management: the next waypoint, skips, arrival | [`goal`] |

pub mod ackermann;
pub mod beacon;
pub mod dead_reckoning;
pub mod encoder_stall;
pub mod filter;
pub mod goal;
pub mod heading;
pub mod pose;
pub mod position_control;
pub mod speed_control;

pub use pose::{Point, Pose};
