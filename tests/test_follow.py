"""stpotr.follow: the bindings against small numpy references, bad input, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stpotr import Tracker, _core, demo, follow


def skeleton(x: float, y: float, yaw: float) -> np.ndarray:
    """A standing skeleton facing ``yaw`` with hips 0.2 m apart (left hip at +y when yaw = 0)."""
    j = np.tile([x, y, 0.9], (17, 1)).astype(np.float64)
    left = np.array([-math.sin(yaw), math.cos(yaw)]) * 0.1
    j[4, :2] += left
    j[1, :2] -= left
    j[10, 2] = 1.6
    return j


def ref_step(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """The unicycle's body-frame arc over one step, rotated into the world."""
    if abs(w) < 1e-12:
        bx, by = v * dt, 0.0
    else:
        bx, by = v * math.sin(w * dt) / w, v * (1 - math.cos(w * dt)) / w
    c, s = math.cos(th), math.sin(th)
    t = (th + w * dt + math.pi) % (2 * math.pi) - math.pi
    return x + c * bx - s * by, y + s * bx + c * by, t


@pytest.mark.parametrize(
    "v,w", [(0.5, 1.3), (0.8, -1.8), (-0.2, 0.4), (0.6, 0.0), (0.6, 1e-4), (0.0, 1.0), (0.3, 3e-3)]
)
def test_diff_drive_matches_numpy(v: float, w: float) -> None:
    s = follow.diff_drive_step(follow.RobotState(0.3, -1.2, 0.7), (v, w), 0.1)
    rx, ry, rt = ref_step(0.3, -1.2, 0.7, v, w, 0.1)
    assert s.x == pytest.approx(rx, abs=1e-12)
    assert s.y == pytest.approx(ry, abs=1e-12)
    assert math.remainder(s.theta - rt, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, 2.8, -2.0])
def test_heading_matches_hip_line(yaw: float) -> None:
    j = skeleton(1.0, 2.0, yaw)
    across = j[4, :2] - j[1, :2]
    ref = math.atan2(-across[0], across[1])  # the hip line turned -90 degrees
    h, source = follow.heading_with_source(j)
    assert source == "hip_line"
    assert math.remainder(h - ref, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert math.remainder(h - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_heading_falls_back_to_velocity_then_previous() -> None:
    a, b = skeleton(0, 0, 0), skeleton(0, 0.1, 0)
    for j in (a, b):
        j[4] = j[0]
        j[1] = j[0] + [0.01, 0.0, 0.2]
    h, src = follow.heading_with_source(np.stack([a, b]), previous=3.0)
    assert src == "velocity" and h == pytest.approx(math.pi / 2)
    h, src = follow.heading_with_source(np.stack([a, a]), previous=3.0)
    assert (h, src) == (3.0, "previous")


def test_goal_modes_and_speed_distance() -> None:
    frames = np.stack([skeleton(0.1 * k, 0, 0) for k in range(3)])
    expect = {
        "ahead": (1.8, 0.0),
        "beside-left": (0.2, 1.6),
        "beside-right": (0.2, -1.6),
        math.pi: (-1.4, 0.0),
    }
    for mode, (x, y) in expect.items():
        g = follow.goal_pose(frames, mode=mode)  # type: ignore[arg-type]
        assert (g.x, g.y) == pytest.approx((x, y), abs=1e-12)
        assert g.theta == pytest.approx(0.0) and g.frame == 2 and g.step == 3
        assert g.speed == pytest.approx(1.0)
    g = follow.goal_pose(frames, distance=1.0, speed_gain=0.5, frame=0)
    assert g.distance == pytest.approx(1.5) and (g.x, g.y) == pytest.approx((1.5, 0.0))
    g = follow.goal_pose(frames, distance=1.0, speed_gain=5.0, max_distance=2.0)
    assert g.distance == 2.0


@pytest.mark.parametrize(
    "call",
    [
        lambda: follow.heading(np.zeros((3, 16, 3))),
        lambda: follow.heading(np.zeros((0, 17, 3))),
        lambda: follow.heading(np.full((2, 17, 3), np.nan)),
        lambda: follow.heading(np.zeros((2, 17, 3)), index=5),
        lambda: follow.heading("walker"),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), distance=-1.0),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), distance=math.nan),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), mode="behind"),  # type: ignore[arg-type]
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), min_distance=3.0, max_distance=2.0),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), frame=2),
        lambda: follow.diff_drive_step(follow.RobotState(math.nan, 0, 0), (0.1, 0.0)),
        lambda: follow.diff_drive_step(follow.RobotState(0, 0, 0), (math.inf, 0.0)),
        lambda: follow.diff_drive_step(follow.RobotState(0, 0, 0), (0.1, 0.0), dt=-0.1),
        lambda: follow.Controller(follow.RobotLimits(v_max=math.nan)),
        lambda: follow.Controller(follow.RobotLimits(v_min=0.5)),
        lambda: follow.Controller(dt=0.0),
    ],
)
def test_bad_input_raises_value_error(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]


def test_limits_respected() -> None:
    drive = follow.DiffDrive()
    lim = drive.limits
    prev = follow.Command()
    for target in [(5.0, 9.0), (-5.0, -9.0), (0.3, 0.0)]:
        for _ in range(30):
            c = drive.limit(prev, target)
            assert lim.v_min <= c.v <= lim.v_max and abs(c.omega) <= lim.omega_max
            assert abs(c.v - prev.v) <= lim.accel_max * drive.dt + 1e-12
            assert abs(c.omega - prev.omega) <= lim.alpha_max * drive.dt + 1e-12
            prev = c


def test_python_defaults_are_the_rust_defaults() -> None:
    """One source: every default a Python caller sees is the core's `Default` (read through the
    binding, `RobotLimits()` etc.), so none can drift."""

    goal = follow.GoalConfig()
    # The functions are the core's (no Python copy of their defaults); called with every
    # GoalConfig default spelled out they give what they give with none.
    assert follow.goal_pose is _core.goal_pose and follow.heading is _core.heading
    fields = ("speed_gain", "min_distance", "max_distance", "min_hip_width", "min_speed", "dt")
    spelled = {k: getattr(goal, k) for k in fields}
    rng = np.random.default_rng(3)
    walk = rng.normal(scale=0.2, size=(1, 17, 3)) + np.linspace(0, 1, 8)[:, None, None] * [1.0, 0.2, 0.0]
    assert follow.goal_pose(walk) == follow.goal_pose(
        walk, goal.distance, goal.mode, frame=goal.frame, step_offset=1, **spelled
    )
    heading_kw = {k: spelled[k] for k in ("min_hip_width", "min_speed", "dt")}
    assert follow.heading_with_source(walk) == follow.heading_with_source(walk, -1, None, **heading_kw)
    cfg = demo.SimConfig()
    for name in ("distance", "speed_gain", "min_distance", "max_distance"):
        assert getattr(cfg, name) == getattr(goal, name), name
    assert cfg.mode == goal.mode and goal.dt == follow.DT
    assert cfg.limits == follow.RobotLimits() and cfg.control == follow.ControllerConfig()
    controller = follow.Controller()
    assert controller.limits == follow.RobotLimits() and controller.config == follow.ControllerConfig()
    assert controller.drive == follow.DiffDrive() and controller.dt == follow.DiffDrive().dt == follow.DT
    assert follow.Command() == follow.Command(0.0, 0.0)


def test_results_cross_as_named_frozen_objects() -> None:
    human = np.stack([skeleton(1.0 + 0.06 * k, 0.3, 0.0) for k in range(1, 21)])
    goal = follow.goal_pose(human)
    assert isinstance(goal, follow.Goal) and goal.step == goal.frame + 1
    solution = follow.Controller().control(follow.RobotState(0.0, 0.0, 0.0), human)
    assert isinstance(solution.command, follow.Command) and isinstance(solution.feasible, bool)
    v, omega = solution
    assert (v, omega) == (solution.v, solution.omega) == solution.command.as_tuple()
    limits = follow.RobotLimits(v_max=0.5)
    with pytest.raises(AttributeError):
        limits.v_max = 1.0  # type: ignore[misc]
    assert list(limits.as_dict()) == ["v_max", "v_min", "omega_max", "accel_max", "alpha_max", "radius"]
    assert repr(limits).startswith("RobotLimits(v_max=0.5, v_min=-0.2,")
    import pickle

    assert pickle.loads(pickle.dumps(limits)) == limits
    assert pickle.loads(pickle.dumps(follow.RobotState(1.0, 2.0, 0.5))) == follow.RobotState(1.0, 2.0, 0.5)
    # Every config class pickles and lists its fields, the constructor's arguments in order.
    for config in (
        follow.ControllerConfig(horizon=12, samples=64),
        _core.TrackerConfig(max_missing=3),
    ):
        assert pickle.loads(pickle.dumps(config)) == config
        assert type(config)(**config.as_dict()) == config
        assert repr(config).startswith(type(config).__name__ + "(" + next(iter(config.as_dict())) + "=")
    drive = follow.DiffDrive(limits)
    state, cmd = drive.step(follow.RobotState(0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0))
    assert cmd == drive.limit((0.0, 0.0), (1.0, 0.0)) and 0.0 < cmd.v <= 0.5 and state.x > 0.0


def test_integers_beyond_64_bits_and_bools_are_refused_by_name_or_value() -> None:
    cases = [
        lambda: follow.ControllerConfig(horizon=2**64),
        lambda: follow.GoalConfig(frame=2**70),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), frame=2**70),
        lambda: follow.goal_pose(np.zeros((2, 17, 3)), step_offset=2**63 - 1),
    ]
    for make in cases:
        with pytest.raises(ValueError, match="out of range"):
            make()
    with pytest.raises(TypeError, match="horizon"):
        follow.ControllerConfig(horizon=True)


def test_goal_config_places_the_goal_as_goal_pose_does_on_its_own_frame() -> None:
    rng = np.random.default_rng(5)
    joints = rng.normal(0, 0.3, (20, 17, 3)) + np.linspace(0, 2, 20)[:, None, None] * np.array([1.0, 0, 0])
    cfg = follow.GoalConfig(1.2, "beside-left", frame=7, speed_gain=0.5, max_distance=3.0)
    got = cfg.goal(joints, 0.3)
    want = follow.goal_pose(
        joints, 1.2, "beside-left", frame=7, speed_gain=0.5, max_distance=3.0, previous_heading=0.3
    )
    assert got == want and got.frame == 7 and got.step == 8
    assert cfg.goal(joints, step_offset=-4).step == 3
    with pytest.raises(ValueError, match="frame"):
        follow.GoalConfig(frame=30).goal(joints)


# ---------------------------------------------------------------------------------------------
# The receding-horizon controller


def walker(t0: float, speed: float = 1.2, turn: float = 0.0, frames: int = 20) -> np.ndarray:
    """The predicted frames t0 + 0.1 .. of a person walking (and turning at `turn` rad/s)."""
    out = []
    x = y = 0.0
    yaw = 0.0
    for k in range(round(t0 * 10) + frames):
        x, y, yaw = x + speed * 0.1 * math.cos(yaw), y + speed * 0.1 * math.sin(yaw), yaw + turn * 0.1
        if k >= round(t0 * 10):
            out.append(skeleton(x, y, yaw))
    return np.stack(out)


@pytest.mark.parametrize("crowd", [False, True])
def test_controller_holds_the_pose_ahead_and_never_plans_into_a_person(crowd: bool) -> None:
    fast = follow.RobotLimits(v_max=1.8, v_min=-0.3, omega_max=2.5, accel_max=1.5, alpha_max=3.0)
    ctl = follow.Controller(fast)
    s, c, warm = follow.RobotState(-1.5, 0.5, 0.0), follow.Command(), None
    zone = []
    for n in range(150):
        t = n / 10
        pred = walker(t, turn=0.15)
        # A bystander walking across the followed person's path at 1 m/s, 8 m along it.
        cross = np.array([[8.0, -6.0 + 0.1 * (n + k)] for k in range(1, 21)]) if crowd else None
        others = [] if cross is None else [cross]
        warm = ctl.control(s, pred, c, others=others, warm=warm)
        assert warm.commands.shape == (20, 2) and warm.path.shape == (20, 3)
        if warm.feasible:  # every planned pose clear of every predicted person
            grown = ctl.config.clearance_growth * 0.1 * np.arange(1, 21)
            for p in [pred[:, 0, :2], *others]:
                gap = np.linalg.norm(warm.path[:, :2] - p, axis=1) - grown
                assert (gap >= ctl.config.min_clearance - 1e-9).all()
        s, c = ctl.drive.step(s, c, warm.command)
        now = pred[0]  # where the person is after this step
        d, bearing = demo.distance_bearing(s.x - now[0, 0], s.y - now[0, 1], follow.heading(now), 0.0)
        assert d > 0.5 and (cross is None or math.hypot(s.x - cross[0, 0], s.y - cross[0, 1]) > 0.5)
        if t >= 6.0:
            zone.append(follow.in_zone(d, bearing))
    if not crowd:  # from behind, ahead of a turning walker within 6 s, and held there
        assert np.mean(zone) > 0.9


def test_controller_is_bitwise_deterministic_across_threads() -> None:
    from concurrent.futures import ThreadPoolExecutor

    ctl = follow.Controller()
    pred = walker(0.0, speed=0.6)
    args = (follow.RobotState(0.5, 1.0, 0.2), pred, (0.2, 0.1))
    first = ctl.control(*args)
    with ThreadPoolExecutor(4) as pool:
        outs = list(pool.map(lambda _: ctl.control(*args), range(8)))
    for o in outs:
        assert o.command == first.command and o.cost == first.cost
        assert np.array_equal(o.commands, first.commands) and np.array_equal(o.path, first.path)
    v, omega = first
    assert (v, omega) == first.command.as_tuple()
    # The path is where the drive takes the planned commands.
    s, prev = args[0], follow.Command(*args[2])
    for k, cmd in enumerate(first.commands):
        s, prev = ctl.drive.step(s, prev, tuple(cmd))
        assert s.as_tuple() == pytest.approx(tuple(first.path[k]), abs=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: follow.ControllerConfig(samples=1),
        lambda: follow.ControllerConfig(temperature=0.0),
        lambda: follow.ControllerConfig(sigma_v=math.nan),
        lambda: follow.ControllerConfig(discount=1.5),
        lambda: follow.ControllerConfig(min_clearance=2.0, safe_clearance=1.0),
        lambda: follow.ControllerConfig(samples=100_000, horizon=1000),
        lambda: follow.Controller(follow.RobotLimits(accel_max=-1.0)),
        lambda: follow.Controller().control((0, 0, 0), np.zeros((0, 17, 3))),
        lambda: follow.Controller().control((0, 0, 0), np.full((20, 17, 3), np.nan)),
        lambda: follow.Controller().control((math.nan, 0, 0), walker(0.0)),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), (math.inf, 0.0)),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), others=[np.full((20, 2), np.nan)]),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), others=[np.zeros((20, 5))]),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), now=np.zeros((3, 2))),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), now=[math.nan, 0.0]),
        lambda: follow.Controller().control((0, 0, 0), walker(0.0), previous_heading=math.nan),
    ],
)
def test_controller_bad_input_raises_value_error(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]


def test_controller_defaults_are_the_cores_and_the_goals() -> None:
    cfg, goal = follow.ControllerConfig(), follow.GoalConfig()
    assert (cfg.distance, cfg.speed_gain, cfg.min_distance, cfg.max_distance) == (
        goal.distance,
        goal.speed_gain,
        goal.min_distance,
        goal.max_distance,
    )
    ctl = follow.Controller()
    assert ctl.config == cfg and ctl.limits == follow.RobotLimits() and ctl.dt == follow.DT
    import pickle

    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert follow.lbgp_reward(1.5, 0.0) == 1.0 and follow.in_zone(1.5, 0.0) and not follow.in_zone(2.1, 0.0)


def test_controller_keeps_clear_of_the_person_moving_as_observed() -> None:
    """Predicted to stand still but seen walking at the robot: with the observed velocity the plan
    keeps clear of where they walk over its first `now_steps`."""
    ctl = follow.Controller()
    standing = np.stack([skeleton(0.0, 0.0, 0.0)] * 20)
    state = (1.2, 0.0, 0.0)
    seen = ctl.control(state, standing, now=[[0.0, 0.0, 0.6, 0.0]])
    held = ctl.control(state, standing, now=[[0.0, 0.0]])
    assert seen.feasible
    k = np.arange(1, ctl.config.now_steps + 1)
    walked = np.stack([0.6 * 0.1 * k, 0 * k], axis=1)
    assert (np.linalg.norm(seen.path[: len(k), :2] - walked, axis=1) >= ctl.config.min_clearance - 1e-9).all()
    # The same plan here, but the walking person comes nearer to it than the held one.
    assert seen.min_clearance < held.min_clearance
    with pytest.raises(ValueError, match="now must have shape"):
        ctl.control(state, standing, now=[[0.0, 0.0, 1.0]])


def test_controller_keeps_its_distance_from_the_person_observed_now() -> None:
    """The soft clearance holds for the person observed now too (`w_now`): predicted to stand
    behind the robot at its follow pose, but seen walking across just in front of it (within the
    soft clearance, outside the hard one), the plan gives them more room with it than without."""
    base = follow.ControllerConfig()
    standing = np.stack([skeleton(0.0, 0.0, 0.0)] * 20)
    state, now = (base.distance, 0.0, 0.0), [[0.8, -0.8, 0.0, 0.8]]
    k = np.arange(1, base.now_steps + 1)
    walked = np.stack([0.8 + 0 * k, -0.8 + 0.8 * 0.1 * k], axis=1)

    def room(w_now: float) -> float:
        ctl = follow.Controller(config=follow.replaced(base, w_now=w_now))
        plan = ctl.control(state, standing, now=now)
        return float(np.linalg.norm(plan.path[: len(k), :2] - walked, axis=1).min())

    assert room(20.0) > room(0.0) + 0.05
    with pytest.raises(ValueError, match="w_now"):
        follow.replaced(base, w_now=-1.0)


def test_now_of_is_the_hip_and_its_velocity_over_the_last_half_second() -> None:
    seen = np.stack([skeleton(0.12 * i, -0.05 * i, 0.0) for i in range(10)])
    row = follow.now_of(seen)
    assert row == pytest.approx([1.08, -0.45, 1.2, -0.5])
    assert follow.now_of(seen[:1]) == pytest.approx([0.0, 0.0, 0.0, 0.0])  # one frame: standing
    assert follow.now_of(seen, 0)[2:] == pytest.approx([0.0, 0.0])
    assert demo.SimConfig().now_velocity_frames == follow.NOW_VELOCITY_FRAMES == 5
    for bad, frames in [(np.zeros((0, 17, 3)), 5), (np.zeros((4, 3)), 5), (seen, -1), (seen * np.nan, 5)]:
        with pytest.raises(ValueError):
            follow.now_of(bad, frames)


def test_now_of_gives_the_bits_of_the_formula_it_states() -> None:
    rng = np.random.default_rng(3)
    seen = rng.normal(size=(10, 17, 3)) + [0.0, 0.0, 1.0]
    f = follow.NOW_VELOCITY_FRAMES
    hip = seen[-1, 0, :2]
    expected = np.concatenate([hip, (hip - seen[-1 - f, 0, :2]) / (f * follow.DT)])
    assert follow.now_of(seen).tobytes() == expected.tobytes()
    for bad_dt in [0.0, math.nan, -0.1]:
        with pytest.raises(ValueError, match="dt"):
            follow.now_of(seen, dt=bad_dt)


def _fed_tracker(frames: int = 12, seed: int = 0) -> Tracker:
    from walkers import walker

    tracker = Tracker()
    for i in range(frames):
        tracker.push(0.1 * i, walker(0.1 * i, seed=seed))
    return tracker


def test_one_call_step_gives_the_bits_of_predict_goal_and_control() -> None:
    """`follow.step` is `tracker.predict`, `goal.goal` and `controller.control` chained in the core."""
    tracker = _fed_tracker()
    goal, controller = follow.GoalConfig(), follow.Controller()
    state, previous = follow.RobotState(2.5, 0.3, 0.1), follow.Command(0.4, 0.05)
    history = tracker.history()
    joints = tracker.predict().joints
    bystander = joints + [1.0, 2.0, 0.0]
    me = follow.now_of(history)
    cases = [  # others, others_now, the `now` control is told
        ([], None, [me]),
        ([bystander], [[2.2, 2.0, 1.2, 0.0]], [me, [2.2, 2.0, 1.2, 0.0]]),
        (
            [bystander[:, 0, :2]],
            None,
            [me, [*bystander[0, 0, :2], 0.0, 0.0]],
        ),  # standing where first predicted
    ]
    for others, others_now, now in cases:
        warm = None
        for _ in range(2):  # cold, then warm-started from the last answer
            step = follow.step(
                tracker, goal, controller, state, previous, others=others, others_now=others_now, warm=warm
            )
            want = controller.control(state, joints, previous, others=others, now=np.array(now), warm=warm)
            assert step.joints.tobytes() == joints.tobytes()
            assert step.goal == goal.goal(joints)
            assert step.solution.commands.tobytes() == want.commands.tobytes()
            assert step.solution.path.tobytes() == want.path.tobytes()
            assert step.solution.cost == want.cost
            warm = step.solution


def test_one_call_step_refuses_what_the_calls_refuse() -> None:
    tracker = _fed_tracker()
    goal, controller = follow.GoalConfig(), follow.Controller()
    ok = follow.RobotState(2.5, 0.3, 0.1)
    with pytest.raises(ValueError, match="not ready|need"):
        follow.step(_fed_tracker(frames=3), goal, controller, ok)
    with pytest.raises(ValueError, match="finite"):
        follow.step(tracker, goal, controller, (math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match="others_now"):
        follow.step(tracker, goal, controller, ok, others=[np.zeros((20, 2))], others_now=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="others\\[0\\]"):
        follow.step(tracker, goal, controller, ok, others=[np.full((20, 2), math.nan)])
    with pytest.raises(TypeError, match="stpotr.Tracker"):
        follow.step(object(), goal, controller, ok)  # type: ignore[arg-type]
    short = _core.Tracker(3)
    for i in range(5):
        short.push(0.1 * i, skeleton(0.1 * i, 0.0, 0.0))
    with pytest.raises(ValueError, match="keeps 3 frames, the model reads 10"):
        _core.follow_step(short, tracker.predictor._model, goal, controller, ok)


def test_margins_from_the_spread_keep_the_robot_further_from_an_unsure_person() -> None:
    """`margins`: extra clearance per step (the prediction's spread at a chosen risk); zeros are
    no margins, to the bit."""
    ctl = follow.Controller()
    person = np.stack([skeleton(2.0 + 0.05 * k, 0.0, math.pi) for k in range(20)])  # walking at the robot
    state = follow.RobotState(0.0, 0.0, 0.0)
    plain = ctl.control(state, person)
    zeros = ctl.control(state, person, margins=[np.zeros(20)])
    assert zeros.commands.tobytes() == plain.commands.tobytes() and zeros.cost == plain.cost
    wide = ctl.control(state, person, margins=[np.linspace(0.1, 1.5, 20)])

    def closest(s: follow.Solution) -> float:
        return float(np.min(np.linalg.norm(s.path[:, :2] - person[:, 0, :2], axis=1)))

    assert closest(wide) > closest(plain) + 0.1
    assert wide.min_clearance < plain.min_clearance  # the margin counts against the clearance
    for bad, message in [
        ([np.full(20, math.nan)], "margins"),
        ([np.zeros(20), np.zeros(20)], "one array per person"),
        ([np.zeros((20, 2))], "shape"),
        ([-np.ones(20)], "margins"),
    ]:
        with pytest.raises(ValueError, match=message):
            ctl.control(state, person, margins=bad)
