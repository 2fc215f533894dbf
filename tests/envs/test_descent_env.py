"""The Gymnasium environment of the descent: the checker, seeding, spaces, reward, ends."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skeleton_exudyn.core.errors import LeftTrack, SceneError
from skeleton_exudyn.envs import OBS_NAMES, SkeletonDescentEnv
from tests.conftest import SCENES


@pytest.fixture(scope="module")
def env() -> SkeletonDescentEnv:
    # through gymnasium.make, so the env has a spec (the checker then tests rgb_array too)
    made = gym.make(
        "skeleton_exudyn.envs:Skeleton-BankedCurve-v0",
        scene=str(SCENES / "banked_curve.toml"),
        duration=0.5,
    )
    return made.unwrapped


def test_check_env_passes_without_warnings(env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)  # includes determinism after a seeded reset
    assert [str(w.message) for w in caught] == []


def test_registered_ids_make_the_env_with_a_scene_keyword(scenes_dir) -> None:
    env = gym.make(
        "skeleton_exudyn.envs:Skeleton-ParkCity-v0",
        scene=str(scenes_dir / "banked_curve.toml"),
        render_mode="rgb_array",
        duration=0.1,
    )
    obs, info = env.reset(seed=3)
    assert env.unwrapped.scene.name == "banked_curve"
    assert obs.shape == (len(OBS_NAMES),) and obs.dtype == np.float32
    assert info["t"] == 0.0 and info["stop_reason"] is None
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (320, 480, 3)
    assert frame.std() > 5  # a picture of the track, not a blank surface
    assert env.metadata["render_fps"] == 25  # 1 / control period (0.04 s)
    assert "Skeleton-BankedCurve-v0" in gym.registry


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


def test_same_seed_same_episode_other_seed_other_start(env) -> None:
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 2)).astype(np.float32)  # 0.4 s
    a = _rollout(env, 7, actions)
    b = _rollout(env, 7, actions)
    c = _rollout(env, 8, actions)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[0, 1] - c[0, 1]) > 1e-4  # the lateral start drawn from np_random


def test_no_start_noise_starts_at_the_scene_start(scenes_dir) -> None:
    env = SkeletonDescentEnv(scenes_dir / "banked_curve.toml", duration=0.1, start_noise=0.0)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    np.testing.assert_array_equal(o1, o2)
    sc = env.scene.start
    assert o1[0] == pytest.approx(sc.station, abs=1e-3)
    assert o1[OBS_NAMES.index("speed")] == pytest.approx(sc.speed, rel=0.02)


def test_observation_on_the_straight_incline(scenes_dir) -> None:
    # sliding straight down a straight incline: the loads sum to cos(slope) of the weight,
    # no heading error, yaw rate, roll or curvature ahead
    env = SkeletonDescentEnv(
        scenes_dir / "straight_incline.toml", duration=0.2, start_noise=0.0, control_period=None
    )
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
    d = dict(zip(OBS_NAMES, obs.astype(float), strict=True))
    slope = float(env.track.centerline.slope(d["s"])[0])
    loads = sum(d[f"load_{k}"] for k in range(1, 5))
    assert loads == pytest.approx(np.cos(slope), abs=0.02)
    assert abs(d["heading"]) < 1e-3 and abs(d["yaw_rate"]) < 1e-3 and abs(d["roll"]) < 1e-3
    assert d["kappa_10"] == d["kappa_30"] == d["kappa_60"] == 0.0


def test_return_is_progress_minus_time_cost_and_time_limit_truncates(scenes_dir) -> None:
    env = SkeletonDescentEnv(
        scenes_dir / "banked_curve.toml", duration=0.5, time_weight=4.0, wall_penalty=0.0
    )
    _, info = env.reset(seed=5)
    s0, total, steps = info["s"], 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(np.array([0.2, -0.1], dtype=np.float32))
        total += r
        steps += 1
        if term or trunc:
            break
    # 0.5 s in periods of 0.04 s: 12 whole periods and a last one of 2 physics steps
    assert trunc and not term and info["stop_reason"] == "time_limit" and steps == 13
    assert info["t"] == pytest.approx(0.5)
    assert total == pytest.approx((info["s"] - s0) - 4.0 * info["t"], rel=1e-9, abs=1e-9)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))


def test_a_physics_stop_terminates_with_the_stop_penalty(scenes_dir, monkeypatch) -> None:
    env = SkeletonDescentEnv(scenes_dir / "banked_curve.toml", duration=0.5, stop_penalty=50.0)
    env.reset(seed=0)

    def leave(m_alpha, m_hs):
        raise LeftTrack("contact 1 beyond the wall top", 0.01, 20.0)

    monkeypatch.setattr(env.stepper, "step", leave)
    _, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
    assert term and not trunc and r == -50.0
    assert info["stop_reason"] == "left_track" and not info["finished"]


def test_actions_are_the_scaled_steering_moments(env, monkeypatch) -> None:
    env.reset(seed=0)
    seen = []
    step = env.stepper.step
    monkeypatch.setattr(env.stepper, "step", lambda a, h: seen.append((a, h)) or step(a, h))
    env.step(np.array([0.5, -2.0], dtype=np.float32))  # out of range: clipped
    p = env.scene.params
    assert seen == [(0.5 * p.m_alpha_max, -1.0 * p.m_hs_max)] * env.repeat  # held: 0.04 s


def test_a_control_period_is_its_physics_steps_with_the_action_held(scenes_dir) -> None:
    # one step of 0.04 s is exactly four steps of dt with the same action: same states, the
    # rewards summed; the episode ends inside a period at the same physics step
    kw = {"duration": 0.3, "start_noise": 1.0}
    slow = SkeletonDescentEnv(scenes_dir / "banked_curve.toml", control_period=0.04, **kw)
    fine = SkeletonDescentEnv(scenes_dir / "banked_curve.toml", control_period=None, **kw)
    assert (slow.repeat, fine.repeat, slow.control_period) == (4, 1, pytest.approx(0.04))
    slow.reset(seed=4)
    fine.reset(seed=4)
    actions = np.random.default_rng(1).uniform(-1, 1, (8, 2)).astype(np.float32)
    for a in actions:
        obs, r, term, trunc, info = slow.step(a)
        total = 0.0
        for _ in range(4):
            obs_f, r_f, term_f, trunc_f, info_f = fine.step(a)
            total += r_f
            if term_f or trunc_f:
                break
        np.testing.assert_array_equal(obs, obs_f)
        assert r == pytest.approx(total, rel=1e-12, abs=1e-12)
        assert (term, trunc, info["t"]) == (term_f, trunc_f, info_f["t"])
        if trunc:
            break
        assert set(info) == {"t", "s"}  # mid-episode info: time and station only
    assert trunc and info["stop_reason"] == "time_limit" and info["t"] == pytest.approx(0.3)
    assert info["finished"] is False and info["finish_time"] is None


def test_the_finish_terminates_with_the_interpolated_crossing_time(scenes_dir) -> None:
    # one physics step per env step, so the steps around the crossing are both seen
    env = SkeletonDescentEnv(
        scenes_dir / "straight_incline.toml", duration=1.0, start_noise=0, control_period=None
    )
    _, info = env.reset(seed=0)
    finish = info["s"] + 0.503  # a finish line crossed inside a step
    env.finish_station = finish
    prev = info
    while True:
        _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        if term or trunc:
            break
        prev = info
    assert term and not trunc and info["finished"] and info["stop_reason"] == "finish"
    assert prev["s"] < finish <= info["s"]
    frac = (finish - prev["s"]) / (info["s"] - prev["s"])
    assert info["finish_time"] == pytest.approx(prev["t"] + frac * env.dt, rel=1e-12)
    assert prev["t"] < info["finish_time"] <= info["t"]


def test_bad_arguments_are_refused(scenes_dir, tmp_path) -> None:
    with pytest.raises(ValueError, match="render_mode"):
        SkeletonDescentEnv(scenes_dir / "banked_curve.toml", render_mode="human")
    for bad in (0.015, 0.0, -0.04, float("nan")):
        with pytest.raises(ValueError, match="control_period"):
            SkeletonDescentEnv(scenes_dir / "banked_curve.toml", control_period=bad)
    with pytest.raises(ValueError, match="start_noise"):
        SkeletonDescentEnv(scenes_dir / "banked_curve.toml", start_noise=-1.0)
    with pytest.raises(SceneError):
        SkeletonDescentEnv(tmp_path / "missing.toml")
    with pytest.raises(SceneError, match="solver.backend"):
        SkeletonDescentEnv(scenes_dir / "banked_curve.toml", backend="nope")
