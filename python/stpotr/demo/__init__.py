"""The follow-ahead demo (`stpotr demo`): closed-loop studies at 10 Hz, scored with LBGP's reward
(Nikdel et al., ICRA 2021). Not the product API (that is `stpotr.follow`); split by job:

- `reward`: the reward and when an episode ends;
- `paths`: human paths from real motion capture;
- `methods`: what the robot believes the person will do;
- `episodes`: one episode, and the clairvoyant bound of one;
- `study`: every episode of a configuration, and its totals;
- `reports`: a study as JSON and Markdown;
- `real_paths`: the studies on people's own recorded paths (`stpotr demo --real`);
- `viz`: top views and rerun recordings.

The human is real 17-joint motion capture. ``walking_base`` takes a real walk: by default DeepMimic's
``walker/0walk_forward`` clip (zlib; the only continuous walking among the permissive recordings:
CMU 01_01/01_03 are jumps and climbing, the climbing takes crawl over boxes), tiled with its own
cycle offset and played at 0.6x (see ``walking_base``); LAFAN1 only when asked for. ``steer``
then bends that walk along a straight, S-shaped or U-shaped path: every frame is re-rotated about
its hip by the difference between the wanted heading and the take's own (smoothed) facing direction,
and the hip path is rebuilt from the take's own per-frame steps turned by that angle. The body
motion stays real; only the global path is bent. Then everything is resampled to 10 Hz.

Each control step: observe the model's last `history_frames` frames (optionally with Gaussian
pose-estimator noise), predict 20 frames (by the method), control, move the robot. The human does
not react to the robot (as in LBGP), so the predictions of an episode are computed in one batch
up front: the same numbers as calling the predictor every step (the Rust core is
bit-deterministic in a batch).
"""

from __future__ import annotations

from .episodes import (
    START_BEARING,
    STARTS,
    Episode,
    SimConfig,
    clairvoyant_bound,
    clairvoyant_config,
    goal_at,
    run_episode,
    start_state,
    true_headings,
)
from .methods import (
    CLAIRVOYANT,
    DEMO_METHODS,
    METHODS,
    Window,
    control_steps,
    future,
    observations,
    predictions,
    shortest_seconds,
    window_of,
)
from .paths import (
    PLAYBACK_RANGE,
    SHAPES,
    Scenario,
    real_scenarios,
    scenario_from_walk,
    steer,
    steer_along,
    synthetic_scenario,
    walking_base,
    wanted_heading,
)
from .reports import episode_details, markdown_table, study_json
from .reward import (
    COLLISION_DISTANCE,
    COLLISION_PENALTY,
    END_DISTANCE,
    NEAR_MISS_DISTANCE,
    distance_bearing,
    in_zone,
    lbgp_reward,
    wrap_deg,
)
from .study import Study, progress, run_study

__all__ = [
    "CLAIRVOYANT",
    "COLLISION_DISTANCE",
    "COLLISION_PENALTY",
    "DEMO_METHODS",
    "END_DISTANCE",
    "METHODS",
    "NEAR_MISS_DISTANCE",
    "PLAYBACK_RANGE",
    "SHAPES",
    "STARTS",
    "START_BEARING",
    "Episode",
    "Scenario",
    "SimConfig",
    "Study",
    "Window",
    "clairvoyant_bound",
    "clairvoyant_config",
    "control_steps",
    "distance_bearing",
    "episode_details",
    "future",
    "goal_at",
    "in_zone",
    "lbgp_reward",
    "markdown_table",
    "observations",
    "predictions",
    "progress",
    "real_scenarios",
    "run_episode",
    "run_study",
    "scenario_from_walk",
    "shortest_seconds",
    "start_state",
    "steer",
    "steer_along",
    "study_json",
    "synthetic_scenario",
    "true_headings",
    "walking_base",
    "wanted_heading",
    "window_of",
    "wrap_deg",
]
