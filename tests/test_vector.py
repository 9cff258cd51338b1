"""F8StallVectorEnv: the native vector env against the single env it batches."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import f8stall  # noqa: F401  (registers the ids)
from f8stall import F8StallEnv, F8StallVectorEnv

N = 4


def make_vec(num_envs=N, **kwargs):
    return gym.make_vec(
        "F8Stall-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def test_make_vec_gives_the_native_vector_env():
    env = make_vec()
    assert isinstance(env, VectorEnv) and isinstance(env.unwrapped, F8StallVectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.single_action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.action_space.shape == (N, 1) and env.observation_space.shape == (N, 3)
    obs, info = env.reset(seed=0)
    assert obs.shape == (N, 3) and obs.dtype == np.float32 and obs in env.observation_space
    assert info == {}
    lag = gym.make_vec("F8StallLag-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert lag.reset(seed=0)[0].shape == (2, 4)


def actions_for(rng, n):
    # Beyond the limit on purpose: clipping must match too.
    return rng.uniform(-1.3, 1.3, size=(n, 1)).astype(np.float32)


@pytest.mark.parametrize("env_id", ["F8Stall-v0", "F8StallLag-v0"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_sub_env_i_is_the_single_env_with_seed_plus_i(env_id, mode):
    kwargs = {"horizon_s": 0.5, "initial_state": {"alpha_deg": [30.0, 58.0]}}
    vec = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    vec.unwrapped.draws_ahead = 3  # several refills of the queued initial states
    singles = [F8StallEnv(env_id, **kwargs) for _ in range(N)]
    seed = 123
    vobs, _ = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        obs, _ = env.reset(seed=seed + i)
        assert obs.tobytes() == vobs[i].tobytes()
    rng = np.random.default_rng(5)
    pending = [False] * N  # NEXT_STEP: the single env resets at this step
    ends = terminations = 0
    for _ in range(400):
        actions = actions_for(rng, N)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:
                obs, _ = env.reset()
                reward, terminated, truncated = 0.0, False, False
                pending[i] = False
                assert not vinfo["_elevator_deg"][i]
            else:
                obs, reward, terminated, truncated, info = env.step(actions[i])
                done = terminated or truncated
                if mode == AutoresetMode.NEXT_STEP:
                    pending[i] = done
                    assert vinfo["_elevator_deg"][i]
                    assert vinfo["elevator_deg"][i] == info["elevator_deg"]
                    assert vinfo["altitude_m"][i] == info["altitude_m"]
                    if done:
                        assert vinfo["_cost"][i] and vinfo["cost"][i] == info["cost"]
                        assert vinfo["recovered"][i] == info["recovered"]
                else:
                    source = vinfo["final_info"] if done else vinfo
                    assert source["elevator_deg"][i] == info["elevator_deg"]
                    if done:
                        assert vinfo["_final_obs"][i]
                        assert vinfo["final_obs"][i].tobytes() == obs.tobytes()
                        assert vinfo["final_info"]["cost"][i] == info["cost"]
                        assert not vinfo["_elevator_deg"][i]
                        obs, _ = env.reset()
                ends += done
                terminations += terminated
            assert obs.tobytes() == vobs[i].tobytes()
            assert (reward, terminated, truncated) == (vrew[i], vterm[i], vtrunc[i])
    # The test covered autoresets after both ways an episode ends.
    assert ends >= 2 * N and terminations >= 1 and ends - terminations >= 1


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_large_vector_envs_step_in_threads_and_still_match_single_envs(mode):
    # From 2048 sub-envs the step runs in chunks, one per core: an odd count splits
    # them unevenly. Watched: both ends of each chunk.
    n = 2101
    kwargs = {"horizon_s": 0.3, "initial_state": {"alpha_deg": [30.0, 58.0]}}
    vec = gym.make_vec(
        "F8Stall-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **kwargs,
    )
    watched = [0, 1050, 1051, n - 1]
    singles = {i: F8StallEnv("F8Stall-v0", **kwargs) for i in watched}
    vobs, _ = vec.reset(seed=7)
    for i, env in singles.items():
        assert env.reset(seed=7 + i)[0].tobytes() == vobs[i].tobytes()
    rng = np.random.default_rng(1)
    pending = dict.fromkeys(watched, False)
    ends = 0
    for _ in range(100):
        actions = actions_for(rng, n)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        info_now = vinfo["final_info"] if mode == AutoresetMode.SAME_STEP else vinfo
        if "_cost" in info_now:
            # Zero wherever no episode ended (the arrays are zeroed on both threads).
            idle = ~info_now["_cost"]
            for key in ("cost", "recovered", "recovery_time_s", "steps", "final_alpha_deg"):
                assert not info_now[key][idle].any(), key
        for i, env in singles.items():
            if pending[i]:
                obs, reward, done = env.reset()[0], 0.0, False
                pending[i] = False
            else:
                obs, reward, terminated, truncated, info = env.step(actions[i])
                done = terminated or truncated
                assert (terminated, truncated) == (vterm[i], vtrunc[i])
                if done:
                    ends += 1
                    for key in ("cost", "recovered", "peak_alpha_deg", "altitude_loss_m"):
                        assert info_now[key][i] == info[key], key
                    if mode == AutoresetMode.SAME_STEP:
                        obs = env.reset()[0]
                    else:
                        pending[i] = True
            assert obs.tobytes() == vobs[i].tobytes()
            assert reward == vrew[i]
    assert ends >= 2 * len(watched)


def test_infos_are_batched_with_masks():
    vec = make_vec(horizon_s=0.05)
    vec.reset(seed=0)
    actions = np.zeros((N, 1), dtype=np.float32)
    for _ in range(4):
        _, _, _, truncated, info = vec.step(actions)
        assert info["_elevator_deg"].all() and "cost" not in info
    _, _, terminated, truncated, info = vec.step(actions)
    assert truncated.all() and not terminated.any()
    for key in f8stall._native.METRIC_NAMES:
        assert info[key].shape == (N,) and info["_" + key].all()
    assert info["steps"].tolist() == [5] * N
    _, rewards, _, _, info = vec.step(actions)  # the autoreset step
    assert not info["_elevator_deg"].any() and (rewards == 0.0).all()


def test_max_episode_steps_truncates():
    vec = make_vec(max_episode_steps=7)
    vec.reset(seed=0)
    for _ in range(6):
        *_, truncated, info = vec.step(np.zeros((N, 1), dtype=np.float32))
        assert not truncated.any()
    *_, truncated, info = vec.step(np.zeros((N, 1), dtype=np.float32))
    assert truncated.all() and info["_cost"].all()


def test_reset_seeds_list_options_and_mask():
    vec = make_vec()
    a, _ = vec.reset(seed=[1, 2, 3, 4])
    b, _ = vec.reset(seed=1)
    np.testing.assert_array_equal(a, b)
    obs, _ = vec.reset(options={"alpha0_deg": 20.0})
    np.testing.assert_array_equal(obs, np.tile(np.float32([math.radians(20.0), 0, 0]), (N, 1)))
    mask = np.array([True, False, False, True])
    obs, _ = vec.reset(options={"alpha0_deg": 10.0, "reset_mask": mask})
    assert obs[0, 0] == obs[3, 0] == np.float32(math.radians(10.0))
    assert obs[1, 0] == obs[2, 0] == np.float32(math.radians(20.0))
    with pytest.raises(ValueError, match="seed has 2 entries"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="alpha_deg"):
        vec.reset(options={"alpha_deg": 1.0})


def test_bad_actions_raise_and_lose_nothing():
    vec = make_vec()
    vec.reset(seed=0)
    before = vec.unwrapped.states.copy()
    bad = np.zeros((N, 1), dtype=np.float32)
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match="sub-env 2 is NaN"):
        vec.step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 1\)"):
        vec.step(np.zeros((3, 1), dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(4, 2\)"):
        vec.step(np.zeros((4, 2)))
    np.testing.assert_array_equal(vec.unwrapped.states, before)
    vec.step(np.zeros(N))  # (N,) is taken too


def test_bad_construction_arguments():
    with pytest.raises(ValueError, match="autoreset_mode='Sometimes'"):
        make_vec(autoreset_mode="Sometimes")
    for bad in (0, -1, 10**8, 2.5, True):
        with pytest.raises(ValueError, match=f"num_envs={bad!r}"):
            make_vec(num_envs=bad)
    with pytest.raises(TypeError, match="bogus"):
        make_vec(bogus=1)
    with pytest.raises(RuntimeError, match="reset"):
        make_vec().step(np.zeros((N, 1), dtype=np.float32))


def test_disabled_autoreset_waits_for_a_masked_reset_as_sync_vector_env_does():
    vec = make_vec(num_envs=2, max_episode_steps=3, autoreset_mode=AutoresetMode.DISABLED)
    sync = gym.make_vec(
        "F8Stall-v0", num_envs=2, max_episode_steps=3, autoreset_mode=AutoresetMode.DISABLED
    )
    for env in (vec, sync):
        env.reset(seed=4)
    zeros = np.zeros((2, 1), dtype=np.float32)
    for _ in range(3):
        a, b = vec.step(zeros), sync.step(zeros)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    assert a[3].all() and b[3].all()
    with pytest.raises(RuntimeError, match="sub-env 0's episode ended and autoreset is disabled"):
        vec.step(zeros)
    mask = np.array([True, False])
    obs_a, _ = vec.reset(options={"reset_mask": mask})
    obs_b, _ = sync.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs_a, obs_b)
    with pytest.raises(RuntimeError, match="sub-env 1's episode ended"):
        vec.step(zeros)


def test_reset_mask_and_seeds_follow_sync_vector_env():
    vec = make_vec(num_envs=3)
    sync = gym.make_vec("F8Stall-v0", num_envs=3)
    for env in (vec, sync):
        env.reset(seed=11)
    assert vec.unwrapped.np_random_seed == sync.np_random_seed == (11, 12, 13)
    for mask, error in [
        ([True, False, True], TypeError),
        (np.zeros(3, dtype=np.int8), TypeError),
        (np.ones(2, dtype=np.bool_), ValueError),
        (np.zeros(3, dtype=np.bool_), ValueError),
    ]:
        for env in (vec, sync):
            with pytest.raises(error, match="reset_mask"):
                env.reset(options={"reset_mask": mask})


FORK_CHILD = """
import multiprocessing as mp, threading, numpy as np, f8stall

def step(vec):
    return vec.step(np.zeros((vec.num_envs, 1), dtype=np.float32))[0][:2].tolist()

def child(vec, q):
    q.put(step(vec))

if __name__ == "__main__":
    vec = f8stall.F8StallVectorEnv(num_envs=4096)
    vec.reset(seed=0)
    # The parent's first large step runs on a thread that is not the main one.
    t = threading.Thread(target=step, args=(vec,))
    t.start(); t.join()
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=child, args=(vec, q))
    p.start()
    got = q.get(timeout=60)
    p.join(timeout=60)
    print("child", got == step(vec), p.exitcode)
"""


def test_a_forked_child_steps_a_large_vector_env(tmp_path):
    """Before: the child hung for ever (the pool's threads do not survive a fork)."""
    script = tmp_path / "fork_child.py"
    script.write_text(FORK_CHILD)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.split() == ["child", "True", "0"], out.stderr


def test_large_vector_envs_stepped_from_two_threads_at_once_match_stepping_alone():
    """The helper threads serve one step at a time; a second thread's large step meanwhile
    runs its chunks itself, with the same results."""
    import threading

    def run(seed, out):
        vec = F8StallVectorEnv(num_envs=4096, max_episode_steps=7)
        vec.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(20):
            obs, rewards, *_ = vec.step(rng.uniform(-1, 1, (4096, 1)).astype(np.float32))
        out[seed] = (obs, rewards)

    alone, together = {}, {}
    for seed in (1, 2):
        run(seed, alone)
    threads = [threading.Thread(target=run, args=(seed, together)) for seed in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for seed in (1, 2):
        np.testing.assert_array_equal(together[seed][0], alone[seed][0])
        np.testing.assert_array_equal(together[seed][1], alone[seed][1])


def _deep(v):
    if v.dtype == object:  # final_obs: one array (or None) per sub-env
        return [None if x is None else np.copy(x) for x in v]
    return np.copy(v)


def _snapshot(out):
    obs, rewards, terminated, truncated, info = out
    infos = {k: _deep(v) for k, v in info.items() if isinstance(v, np.ndarray)}
    return [np.copy(obs), np.copy(rewards), np.copy(terminated), np.copy(truncated), infos]


def _same(out, snap):
    obs, rewards, terminated, truncated, info = out
    for got, want in zip([obs, rewards, terminated, truncated], snap[:4], strict=True):
        np.testing.assert_array_equal(got, want)
    assert {k for k, v in info.items() if isinstance(v, np.ndarray)} == set(snap[4])
    for k, want in snap[4].items():
        if isinstance(want, list):
            assert [x is None for x in info[k]] == [x is None for x in want]
            for got, w in zip(info[k], want, strict=True):
                if w is not None:
                    np.testing.assert_array_equal(got, w)
        else:
            np.testing.assert_array_equal(info[k], want)


@pytest.mark.parametrize(
    "env_id, mode",
    [
        ("F8Stall-v0", AutoresetMode.NEXT_STEP),
        ("F8Stall-v0", AutoresetMode.SAME_STEP),
        ("F8StallRobust-v0", AutoresetMode.NEXT_STEP),
    ],
)
def test_outputs_the_caller_holds_are_never_written_again(env_id, mode):
    # The core reuses a step's arrays and info dict two steps later when nobody else
    # holds them: whatever the caller keeps (the outputs, a view, an info dict it
    # added to, an array made read-only) must stay as it was returned.
    env = gym.make_vec(
        env_id,
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        max_episode_steps=7,
    )
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    kept, snaps, views = [], [], []
    for k in range(40):
        out = env.step(rng.uniform(-1, 1, (3, 1)).astype(np.float32))
        if k % 5 == 0:
            kept.append(out)
            snaps.append(_snapshot(out))
        elif k % 5 == 1:
            views.append((out[0][1:], np.copy(out[0][1:])))
        elif k % 5 == 2:
            out[4]["mine"] = k  # a wrapper's key; the dict is then let go
        elif k % 5 == 3:
            out[0].flags.writeable = False
        del out
        _, _, _, _, info = env.step(np.zeros((3, 1), np.float32))
        assert "mine" not in info
    for out, snap in zip(kept, snaps, strict=True):
        _same(out, snap)
    for view, copy in views:
        np.testing.assert_array_equal(view, copy)
    for _ in range(6):
        obs, rewards, terminated, truncated, info = env.step(np.zeros((3, 1), np.float32))
        assert obs.flags.writeable and rewards.flags.writeable


def test_the_common_step_is_one_native_call_and_the_env_is_still_collected():
    import gc
    import weakref

    env = make_vec()
    assert type(env.step).__name__ == "builtin_function_or_method"
    # Where Python has work to do at every step, the class's own step runs.
    for kwargs in ({"autoreset_mode": AutoresetMode.SAME_STEP},):
        assert not isinstance(make_vec(**kwargs).step, type(env.step))
    robust = gym.make_vec("F8StallRobust-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert not isinstance(robust.step, type(env.step))

    class Mine(F8StallVectorEnv):
        def step(self, actions):
            return super().step(actions)

    mine = Mine(num_envs=2)
    assert mine.step.__func__ is Mine.step
    mine.reset(seed=0)
    assert mine.step(np.zeros((2, 1), np.float32))[0].shape == (2, 3)
    # The env and its core hold each other (the refill callback): the cycle collector
    # frees them.
    ref = weakref.ref(env)
    del env
    gc.collect()
    assert ref() is None
