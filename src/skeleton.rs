//! The skeleton and the rate, named once for Rust (`python/stpotr/skeleton.py` for Python): 17
//! joints in Human3.6M order, their parents and hips; the 10 Hz rate; the window of the shipped
//! configs (a loaded model's own `n_in` / `n_out` is what counts where there is one); and how
//! far and how fast a person's joints can be.

/// Joints of one frame.
pub const N_JOINTS: usize = 17;
pub const HIP: usize = 0;
pub const RIGHT_HIP: usize = 1;
pub const LEFT_HIP: usize = 4;
pub const THORAX: usize = 8;
pub const LEFT_SHOULDER: usize = 11;
pub const RIGHT_SHOULDER: usize = 14;
/// Left/right joint pairs: hips, knees, feet, shoulders, elbows, wrists.
pub const MIRROR_PAIRS: [(usize, usize); 6] =
    [(1, 4), (2, 5), (3, 6), (11, 14), (12, 15), (13, 16)];
/// Parent of each joint (the hip's own entry unused).
pub const PARENTS: [usize; N_JOINTS] = [0, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15];
/// Frames per second of every model's history and prediction.
pub const RATE_HZ: f64 = 10.0;
/// Seconds between frames: the prediction's spacing and the default control period.
pub const DT: f64 = 1.0 / RATE_HZ;
/// Frames the network of the shipped configs sees (its config's `n_in`; the bundled model reads
/// 10, its config's `history`, so [`crate::Model::n_in`] is 10) and predicts.
pub const N_IN: usize = 5;
pub const N_OUT: usize = 20;

/// History coordinates beyond this (metres, either sign) are refused: far beyond any world frame
/// a robot uses (UTM northings are ~1e7 m), and within f64's sub-millimetre precision.
pub const MAX_COORDINATE: f64 = 1e9;

/// A predicted hip farther from the last observed one than this speed (m/s) times the time of its
/// frame ((k + 1) x [`DT`] for output frame k) is refused
/// ([`crate::InputError::ImplausiblePrediction`]): no person moves so fast (sprinters peak near 12.4
/// m/s), so such a prediction comes from a history no person made or from corrupt weights. The
/// bundled model's predictions stay below 4.1 m/s by this measure on 40,146 windows of real
/// recordings (climbing, dance, boxing and acrobatics among them).
pub const MAX_HIP_SPEED: f64 = 15.0;
