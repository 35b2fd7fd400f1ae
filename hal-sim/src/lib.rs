//! hal-sim library.
