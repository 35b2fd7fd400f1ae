//! The rover's three devices as time-driven state machines: no threads, no ptys, so
//! tests can run them faster than real time. Time is a [`std::time::Duration`] since
//! power-up, passed in by the caller; [`crate::serve`] runs them in real time.

pub(crate) mod counter;
pub(crate) mod gx1;
pub(crate) mod sv203;
