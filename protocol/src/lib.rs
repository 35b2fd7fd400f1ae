//! Messages and framings of the agent link.
#![cfg_attr(not(feature = "std"), no_std)]
