"""Gymnasium conformance of every registered id.

What Gymnasium's own env tests ask of its envs (``tests/envs/test_envs.py``,
``test_rendering.py``, ``test_action_dim_check.py``), asked of ours: the env checker
with its render check and no warnings, the same seed giving the same episode, a
pickled or deep-copied env going on as the original, every declared render mode
rendering, bad actions refused clearly and out-of-box ones clipped, consistent
metadata; and the native vector env against ``SyncVectorEnv`` over single envs.
"""

from __future__ import annotations

import copy
import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import SyncVectorEnv

import f8stall

ENV_IDS = f8stall.ENV_IDS
METRIC_NAMES = f8stall._native.METRIC_NAMES
SEED = 42


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    """No window on a desktop either: human rendering goes to SDL's dummy display (the
    env does not choose a video driver itself)."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


def assert_same(a, b, where: str = "value") -> None:
    """``a`` and ``b`` alike to the bit: types, keys, dtypes, shapes and values (a NaN
    matches a NaN)."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} vs {sorted(b)}"
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (
            f"{where}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
        )
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                assert_same(x, y, f"{where}[{i}]")
        else:
            assert a.tobytes() == b.tobytes(), f"{where}: {a} vs {b}"
    elif isinstance(a, float):
        assert a == b or (math.isnan(a) and math.isnan(b)), f"{where}: {a!r} vs {b!r}"
    else:
        assert a == b, f"{where}: {a!r} vs {b!r}"


def no_warnings(caught) -> list[str]:
    return [f"{w.category.__name__}: {w.message}" for w in caught]


def random_actions(env_id: str, n: int, seed: int = SEED) -> list[np.ndarray]:
    space = gym.make(env_id).action_space
    space.seed(seed)
    return [space.sample() for _ in range(n)]


# --- the env checker (test_envs.py: test_all_env_api, test_all_env_passive_env_checker) ---


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "human"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checker_with_its_render_check_passes_without_warnings(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert no_warnings(caught) == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_passive_env_checker_of_make_is_silent(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        env.reset(seed=SEED)
        env.step(env.action_space.sample())
        env.close()
    assert no_warnings(caught) == []


# --- determinism (test_envs.py: test_env_determinism_rollout) ---


def rollout(env, actions, seed: int) -> list[tuple]:
    """Reset with ``seed``, then step ``actions``; an ended episode is followed by a
    reset without a seed (the env's own generator goes on)."""
    record = [env.reset(seed=seed)]
    for action in actions:
        step = env.step(action)
        assert step[0] in env.observation_space
        record.append(step)
        if step[2] or step[3]:
            record.append(env.reset())
    return record


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_episodes(env_id):
    actions = random_actions(env_id, 300)
    a = rollout(gym.make(env_id, max_episode_steps=60), actions, SEED)
    b = rollout(gym.make(env_id, max_episode_steps=60), actions, SEED)
    assert len(a) > len(actions) + 4  # several episodes, so several resets
    assert_same(a, b, "rollout")
    other = rollout(gym.make(env_id, max_episode_steps=60), actions, SEED + 1)
    assert a[0][0].tobytes() != other[0][0].tobytes()


# --- pickling (test_envs.py: test_pickle_env), and deepcopy, mid-episode ---

CLONES = {
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "deepcopy": copy.deepcopy,
}


@pytest.mark.parametrize("clone", sorted(CLONES))
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_copy_taken_mid_episode_goes_on_as_the_original(env_id, clone):
    env = gym.make(env_id, max_episode_steps=150)
    env.reset(seed=SEED)
    actions = iter(random_actions(env_id, 150))
    for _ in range(40):
        env.step(next(actions))
    twin = CLONES[clone](env)
    assert twin is not env and twin.unwrapped is not env.unwrapped
    scratch = CLONES[clone](env)  # flown elsewhere: the copies share no state
    for _ in range(5):
        scratch.step(np.array([-1.0], dtype=np.float32))
    ended = False
    for i, action in enumerate(actions):
        mine, theirs = env.step(action), twin.step(action)
        assert_same(mine, theirs, f"step {40 + i}")
        ended = mine[2] or mine[3]
        if ended:
            break
    assert ended
    assert_same(env.reset(), twin.reset(), "reset after the episode")  # the generator too
    assert_same(env.reset(seed=7), twin.reset(seed=7), "reset(seed=7)")
    action = np.array([0.3], dtype=np.float32)
    assert_same(env.step(action), twin.step(action), "step after reset(seed=7)")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_pickled_rgb_array_env_renders_the_same_frame(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=SEED)
    for action in random_actions(env_id, 30):
        env.step(action)
    twin = pickle.loads(pickle.dumps(env))
    assert_same(env.render(), twin.render(), "frame")


# --- rendering (test_rendering.py) ---

FRAME_SHAPE = (400, 600, 3)  # the documented 400 x 600 picture


def check_frame(frame) -> None:
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == FRAME_SHAPE


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_declared_render_mode_renders(env_id):
    modes = gym.make(env_id).metadata["render_modes"]
    assert "rgb_array" in modes and "human" in modes
    for mode in modes:
        env = gym.make(env_id, render_mode=mode)
        assert env.render_mode == mode
        env.reset(seed=SEED)
        for _ in range(2):
            frame = env.render()
            if mode == "rgb_array":
                check_frame(frame)
            else:
                assert frame is None
            env.step(env.action_space.sample())
        env.close()
        env.close()  # closing twice is allowed


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_fps_of_the_class_is_the_instances(env_id):
    cls = type(gym.make(env_id).unwrapped)
    for mode in (None, *cls.metadata["render_modes"]):
        env = gym.make(env_id, render_mode=mode)
        assert env.metadata["render_fps"] == cls.metadata["render_fps"], f"render_mode={mode}"
        assert env.metadata["render_modes"] == cls.metadata["render_modes"], f"render_mode={mode}"
        env.close()


# --- actions (test_action_dim_check.py) ---

WRONG_SHAPES = {
    "two values": np.zeros(2, dtype=np.float32),
    "empty": np.zeros(0, dtype=np.float32),
    "a dimension too many": np.zeros((1, 1), dtype=np.float32),
    "a batch": np.zeros((2, 1), dtype=np.float32),
    "a list of two": [0.1, 0.2],
}


@pytest.mark.parametrize("action", WRONG_SHAPES.values(), ids=WRONG_SHAPES.keys())
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_wrong_action_shape_raises_naming_it(env_id, action):
    env = gym.make(env_id)
    env.reset(seed=SEED)
    before = env.unwrapped.state.copy()
    with pytest.raises(ValueError, match="action .*" + re.escape(str(np.shape(action)))):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.state, before)
    env.step(np.zeros(1, dtype=np.float32))  # still usable


WRONG_DTYPES = {
    "strings": (np.array(["up"]), "up"),
    "a string": ("up", "up"),
    "complex": (np.array([0.5 + 0.5j]), "complex"),
    "None": (None, "None"),
    "objects": (np.array([None], dtype=object), "None"),
}


@pytest.mark.parametrize(("action", "named"), WRONG_DTYPES.values(), ids=WRONG_DTYPES.keys())
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_non_real_action_raises_naming_it(env_id, action, named):
    env = gym.make(env_id)
    env.reset(seed=SEED)
    before = env.unwrapped.state.copy()
    # Refused, not taken with a warning (numpy's ComplexWarning, say).
    with pytest.raises((TypeError, ValueError)) as excinfo:
        env.step(action)
    message = str(excinfo.value)
    assert "action" in message and named in message, message
    np.testing.assert_array_equal(env.unwrapped.state, before)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_real_dtypes_of_the_right_shape_are_taken(env_id):
    def first_step(action):
        env = gym.make(env_id)
        env.reset(seed=SEED)
        return env.step(action)

    reference = first_step(np.array([0.5], dtype=np.float32))
    for action in (np.array([0.5]), np.array([0.5], dtype=np.float16), [0.5], (0.5,)):
        assert_same(first_step(action), reference, f"{action!r}")
    unit = first_step(np.array([1.0], dtype=np.float32))
    assert_same(first_step(np.array([1])), unit, "an int array")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_actions_outside_the_box_are_clipped_not_refused(env_id):
    space = gym.make(env_id).action_space
    for bound, beyond in ((space.high, space.high + 100), (space.low, space.low - 100)):
        at, past = gym.make(env_id), gym.make(env_id)
        at.reset(seed=SEED)
        past.reset(seed=SEED)
        for _ in range(20):
            assert_same(past.step(beyond), at.step(bound), f"{beyond} against {bound}")


# --- the info at the end of an episode ---


def assert_metrics(info) -> None:
    assert set(METRIC_NAMES) <= set(info), sorted(info)
    for key in METRIC_NAMES:
        want = bool if key in ("recovered", "diverged") else int if key == "steps" else float
        assert type(info[key]) is want, f"{key}: {info[key]!r}"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_truncation_by_max_episode_steps_carries_the_metrics(env_id):
    env = gym.make(env_id, max_episode_steps=5)
    env.reset(seed=SEED)
    for _ in range(5):
        *_, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
    assert truncated and not terminated
    assert_metrics(info)
    assert info["steps"] == 5
    assert math.isnan(info["recovery_time_s"])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_divergence_has_a_nan_recovery_time(env_id):
    env = gym.make(env_id)
    env.reset(options={"state": [math.radians(58.0), 0.0, math.radians(150.0)]})
    terminated = False
    while not terminated:
        *_, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
        assert not truncated
    assert_metrics(info)
    assert info["diverged"] and not info["recovered"]
    assert math.isnan(info["recovery_time_s"])


# --- the native vector env against SyncVectorEnv over single envs ---

NUM_ENVS = 3


def present(info: dict) -> dict:
    """A batched info as (mask, values under it) for each key some sub-env has: the
    keys whose mask is all False (and the values under a False) carry nothing."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        mask = info["_" + key]
        if mask.any():
            out[key] = (mask, present(value) if isinstance(value, dict) else value[mask])
    return out


def vector_pair(env_id: str, **kwargs):
    vec = gym.make_vec(env_id, num_envs=NUM_ENVS, vectorization_mode="vector_entry_point", **kwargs)
    sync = SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(NUM_ENVS)])
    assert vec.single_observation_space == sync.single_observation_space
    assert vec.single_action_space == sync.single_action_space
    assert vec.observation_space == sync.observation_space
    assert vec.action_space == sync.action_space
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    return vec, sync


def assert_same_steps(vec, sync, actions) -> list[dict]:
    """Steps both with ``actions``; returns the (vector env's) infos."""
    infos = []
    for t, action in enumerate(actions):
        mine, theirs = vec.step(action), sync.step(action)
        names = ("obs", "rewards", "terminated", "truncated")
        for name, x, y in zip(names, mine[:4], theirs[:4], strict=True):
            assert_same(x, y, f"step {t} {name}")
        assert_same(present(mine[4]), present(theirs[4]), f"step {t} info")
        infos.append(mine[4])
    return infos


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_is_sync_vector_env_through_truncations(env_id):
    vec, sync = vector_pair(env_id, max_episode_steps=5)
    vobs, vinfo = vec.reset(seed=SEED)
    sobs, sinfo = sync.reset(seed=SEED)
    assert_same(vobs, sobs, "reset obs")
    assert_same(present(vinfo), present(sinfo), "reset info")
    rng = np.random.default_rng(SEED)
    actions = rng.uniform(-1.2, 1.2, size=(14, NUM_ENVS, 1)).astype(np.float32)
    infos = assert_same_steps(vec, sync, actions)
    ends = [t for t, info in enumerate(infos) if "_cost" in info and info["_cost"].any()]
    assert ends == [4, 10]  # truncated after 5 steps, autoreset, 5 more
    assert infos[4]["recovery_time_s"].dtype == np.float64
    assert np.isnan(infos[4]["recovery_time_s"]).all()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_is_sync_vector_env_through_a_divergence(env_id):
    vec, sync = vector_pair(env_id)
    options = {"state": [math.radians(58.0), 0.0, math.radians(150.0)]}
    assert_same(vec.reset(seed=SEED, options=options), sync.reset(seed=SEED, options=options))
    actions = np.full((60, NUM_ENVS, 1), -1.0, dtype=np.float32)
    infos = assert_same_steps(vec, sync, actions)
    ended = [info for info in infos if "_diverged" in info and info["_diverged"].any()]
    # A drawn plant may survive the start that departs the nominal one.
    assert ended and (ended[0]["diverged"].all() or f8stall.Spec.builtin(env_id).stochastic)
