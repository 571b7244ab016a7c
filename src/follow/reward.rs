//! LBGP's per-step follow-ahead reward (Nikdel et al., "LBGP: Learning based goal planning for
//! autonomous following in front", ICRA 2021), which every study scores and the controller's
//! cost can weigh: the distance band 1-2 m and the bearing within 25 degrees of the wanted one.

/// The bearing (degrees) within which the robot is in LBGP's bonus zone (with 1-2 m away).
pub const ZONE_BEARING_DEG: f64 = 25.0;

/// The reward of one step: the robot `d` metres from the person, `bearing_deg` degrees from the
/// wanted bearing (0 = exactly where it should be around the person). In [-1, 1].
pub fn lbgp_reward(d: f64, bearing_deg: f64) -> f64 {
    let mut r = 0.0;
    if d < 0.3 {
        r -= 1.0;
    }
    if d < 0.5 {
        r = -1.3;
    } else if (d - 1.5).abs() < 0.5 {
        r += 0.5 * (0.5 - (d - 1.5).abs());
    } else if d >= 2.0 {
        r -= 0.25 * (d - 2.0);
    } else if d < 1.0 {
        r -= 1.0 - d;
    }
    let b = bearing_deg.abs();
    if b < ZONE_BEARING_DEG {
        r += 0.5 * (ZONE_BEARING_DEG - b) / ZONE_BEARING_DEG;
    } else {
        r -= 0.25 * b / 180.0;
    }
    if in_zone(d, bearing_deg) {
        r += 0.25;
    }
    r.clamp(-1.0, 1.0)
}

/// LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing.
pub fn in_zone(d: f64, bearing_deg: f64) -> bool {
    (d - 1.5).abs() < 0.5 && bearing_deg.abs() < ZONE_BEARING_DEG
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_band_and_floor() {
        assert_eq!(lbgp_reward(1.5, 0.0), 1.0);
        assert!(in_zone(1.5, 0.0) && !in_zone(2.0, 0.0) && !in_zone(1.5, 25.0));
        // Outside the zone, further or more off-bearing is worse.
        assert!(lbgp_reward(2.5, 0.0) < lbgp_reward(2.2, 0.0));
        assert!(lbgp_reward(1.5, 90.0) < lbgp_reward(1.5, 40.0));
        assert_eq!(lbgp_reward(0.4, 90.0), -1.0);
        assert_eq!(lbgp_reward(50.0, 180.0), -1.0);
    }
}
