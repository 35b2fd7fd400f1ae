//! rover-fw library.
