//! LBGP's follow-ahead reward and bonus zone (`src/follow/reward.rs`).

use super::*;

/// LBGP's per-step follow-ahead reward for a robot `distance` m from the person and
/// `bearing_deg` degrees from the wanted bearing; in [-1, 1].
#[pyfunction]
pub(super) fn lbgp_reward(distance: f64, bearing_deg: f64) -> f64 {
    follow::lbgp_reward(distance, bearing_deg)
}

/// LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing.
#[pyfunction]
pub(super) fn in_zone(distance: f64, bearing_deg: f64) -> bool {
    follow::in_zone(distance, bearing_deg)
}
