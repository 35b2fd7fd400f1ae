//! Shared harness for the workspace's integration tests.
