//! basestation library.
