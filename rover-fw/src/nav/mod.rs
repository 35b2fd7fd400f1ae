//! Navigation on the rover: localisation, control and goal management.

use serde::Deserialize;

/// Lab-tunable navigation settings, the `[nav]` table of the rover's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    /// Localisation loop rate, Hz (thesis: 20 Hz).
    pub localisation_hz: f64,
    /// Goal-management loop rate, Hz (thesis: 20 Hz).
    pub goal_hz: f64,
    /// Control loop rate, Hz (thesis: 10 Hz, limited by the servo line).
    pub control_hz: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            localisation_hz: 20.0,
            goal_hz: 20.0,
            control_hz: 10.0,
        }
    }
}
