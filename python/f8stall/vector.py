"""``F8StallVectorEnv``: N F-8 plants stepped in Rust in one call."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from f8stall import _native
from f8stall._initial import draw_episodes, state_from_options
from f8stall._spec import make_spec
from f8stall.env import F8StallEnv, check_max_episode_steps
from f8stall.typing import EpisodeMetrics

#: A step's five results, and what the core adds when queues ran empty or episodes ended.
_Step = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]
_Extra = tuple[np.ndarray, dict[str, Any] | None] | None


class F8StallVectorEnv(VectorEnv):
    """``num_envs`` independent ``F8StallEnv`` plants, stepped together natively.

    ``gymnasium.make_vec("F8Stall-v0", num_envs=N, vectorization_mode="vector_entry_point")``
    builds it (the keyword arguments of ``F8StallEnv`` apply). Every sub-env runs the
    single env's native step, so sub-env ``i`` is bit for bit ``F8StallEnv`` given
    the same initial state and actions; ``reset(seed=s)`` seeds sub-env ``i`` with
    ``s + i`` (as ``SyncVectorEnv`` does) and each sub-env draws its initial states
    from its own ``np_random`` like the single env, so sub-env ``i`` of a vector env
    reset with seed ``s`` flies the episodes of a single env reset with seed
    ``s + i``, autoresets included.

    Actions: ``(N, 1)`` (or ``(N,)``) float32. Observations: ``(N, 3)`` float32 (4
    with the lag), written by Rust straight into the array returned: nothing is copied
    after the plant step, and the caller may keep it. The arrays and the info dict of a
    step that nobody holds any more (no reference, view or weak reference left) are
    written again two steps later instead of new ones being made; what the caller
    keeps is never written again.

    ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default: the step
    after an episode ends resets that sub-env, ignoring its action, with reward 0) or
    ``AutoresetMode.SAME_STEP`` (the ending step returns the new episode's first
    observation, the last one in ``info["final_obs"]`` and the ending step's info
    in ``info["final_info"]``). Truncation comes at the smaller of
    ``max_episode_steps`` and the spec's horizon.

    ``info`` is batched as Gymnasium's vector envs do: every key has a ``_key`` mask
    of the sub-envs it is valid for. ``elevator_deg`` and ``altitude_m`` are there
    for every sub-env that stepped; the protocol metrics (``recovered``, ``cost``,
    ...; ``recovery_time_s`` NaN when it has none) for those whose episode ended.
    """

    metadata = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
        "render_fps": F8StallEnv.metadata["render_fps"],
    }

    #: Initial states drawn ahead per sub-env, one numpy call for this many episodes.
    draws_ahead = 16

    def __init__(
        self,
        num_envs: int = 1,
        env_id: str = "F8Stall-v0",
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r}: the vector env does not render; render a "
                'single env (gymnasium.make("F8Stall-v0", render_mode="rgb_array"))'
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r}: expected one of "
                f"{[m.value for m in AutoresetMode]}"
            ) from None
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or not 1 <= num_envs <= _native.MAX_ENVS
        ):
            raise ValueError(
                f"num_envs={num_envs!r}: must be an integer from 1 to {_native.MAX_ENVS}"
            )
        self.plant_spec = make_spec(env_id, kwargs)
        # Read once: step() asks every call, and the spec's getter is a native call.
        self._stochastic = self.plant_spec.stochastic
        self._core = _native.VectorCore(
            self.plant_spec, int(num_envs), check_max_episode_steps(max_episode_steps), mode.value
        )
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        step_s = self.plant_spec.dt_s * self.plant_spec.action_repeat
        self.metadata = {
            **type(self).metadata,
            "autoreset_mode": mode,
            "render_fps": max(1, round(1.0 / step_s)),
        }
        self.render_mode = None
        high = self._core.obs_high
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        if (
            type(self).step is F8StallVectorEnv.step
            and not self._stochastic
            and mode != AutoresetMode.SAME_STEP
        ):
            # The whole step in one native call, no Python frame: there is no plant
            # info to add nor final_* to build, and the core calls back only to refill
            # emptied queues (a subclass's own step is left alone).
            self._core.set_refill(self._refill)
            self.step = self._core.step_whole

    def _refill(self, indices: np.ndarray) -> None:
        draws = [draw_episodes(self.plant_spec, self._rngs[i], self.draws_ahead) for i in indices]
        states = np.stack([d[0] for d in draws])
        seeds = None if draws[0][1] is None else np.stack([d[1] for d in draws])
        self._core.push_initial_states([int(i) for i in indices], states, seeds)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        """Each sub-env's seed, as ``SyncVectorEnv`` gives them (``-1`` where it was
        seeded from entropy, as ``gymnasium.utils.seeding`` does)."""
        return tuple(self._seeds)

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed has {len(seeds)} entries: expected one per sub-env "
                    f"(num_envs={self.num_envs})"
                )
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        else:
            _check_reset_mask(mask, self.num_envs)
        given = state_from_options(self.plant_spec, options)
        if given is not None:
            try:  # before anything changes
                self._core.check_state(given)
            except ValueError as e:
                raise ValueError(f"reset options {options}: {e}") from None
        indices = np.flatnonzero(mask)
        reseeded = []
        for i in indices:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
                self._core.clear_queue(int(i))
                reseeded.append(i)
        if reseeded:
            self._refill(np.array(reseeded))
        for i in indices:
            # Without options: the next of the draws a single env seeded alike makes at
            # its resets, in the same order.
            self._core.reset_env(int(i), given)
        hungry = [i for i in indices if self._core.queue_len(int(i)) == 0]
        if hungry:
            self._refill(np.array(hungry))
        info: dict[str, Any] = {}
        if self.plant_spec.stochastic:
            # Batched as SyncVectorEnv batches the single env's reset info.
            for i in indices:
                info = self._add_info(info, {"plant": self.plant(int(i))}, int(i))
        return self._core.observations(), info

    def plant(self, i: int) -> dict[str, Any] | None:
        """The plant sub-env ``i``'s episode drew (see ``F8StallEnv.plant``)."""
        text = self._core.plant_json(int(i))
        return None if text is None else json.loads(text)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        # One frame and no attribute lookups on the common step (no endings, no
        # refill, nominal plant): at 64 sub-envs the Python around the native step
        # was a tenth of the call.
        try:
            obs, rewards, terminated, truncated, info, extra = self._core.step(actions)
        except Exception:
            if self._rngs[0] is None:
                raise RuntimeError("step() before reset(): call reset() first") from None
            raise
        if extra is None and not self._stochastic:
            return obs, rewards, terminated, truncated, info
        return self._settle((obs, rewards, terminated, truncated, info), extra)

    def _settle(self, out: _Step, extra: _Extra) -> _Step:
        """The rest of a step that refilled, ended or drew plants."""
        out = self._ended(out, extra)
        if not self._stochastic:
            return out
        # The new episodes' reset infos (their plants), where SyncVectorEnv puts them:
        # the autoreset step (NEXT_STEP) or the ending one (SAME_STEP).
        obs, rewards, terminated, truncated, info = out
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            reset_now = info.get("_final_obs", np.zeros(self.num_envs, dtype=np.bool_))
        elif self.autoreset_mode == AutoresetMode.NEXT_STEP:
            reset_now = ~info["_elevator_deg"]
        else:  # DISABLED: the caller's reset() reports the plant
            return out
        for i in np.flatnonzero(reset_now):
            info = self._add_info(info, {"plant": self.plant(int(i))}, int(i))
        return obs, rewards, terminated, truncated, info

    def _ended(self, out: _Step, extra: _Extra) -> _Step:
        """Refills the emptied queues; the endings' metrics into ``info``."""
        if extra is None:
            return out
        hungry, ended = extra
        if hungry.size:
            self._refill(hungry)
        if ended is None:
            return out
        obs, rewards, terminated, truncated, info = out
        elevator_deg, altitude_m, stepped = (
            info["elevator_deg"],
            info["altitude_m"],
            info["_elevator_deg"],
        )
        ended_mask = ended["mask"]
        # The metrics in the batched form already: each key with its "_" mask.
        metrics = ended["metrics"]
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            info.update(metrics)
            return obs, rewards, terminated, truncated, info
        # SAME_STEP: what ended is reported under final_*; the top level holds the new
        # episodes' (empty) reset infos for those sub-envs.
        running = stepped & ~ended_mask
        final = np.full(self.num_envs, None, dtype=object)
        final_obs = ended["final_obs"]
        for i in np.flatnonzero(ended_mask):
            final[i] = final_obs[i]
        final_info: dict[str, Any] = {
            "elevator_deg": elevator_deg,
            "_elevator_deg": ended_mask,
            "altitude_m": altitude_m,
            "_altitude_m": ended_mask,
            **metrics,
        }
        info = {
            "elevator_deg": elevator_deg,
            "_elevator_deg": running,
            "altitude_m": altitude_m,
            "_altitude_m": running,
            "final_obs": final,
            "_final_obs": ended_mask,
            "final_info": final_info,
            "_final_info": ended_mask,
            # For adapters that report whole episodes (f8stall.sb3's ``episode``).
            "_episode_return": ended["episode_return"],
            "_episode_steps": ended["episode_steps"],
        }
        return obs, rewards, terminated, truncated, info

    def episode_metrics(self, i: int) -> EpisodeMetrics:
        """The protocol metrics of sub-env ``i``'s episode so far."""
        return self._core.metrics(int(i))  # type: ignore[return-value]

    @property
    def states(self) -> np.ndarray:
        """The plant states ``(N, 4)`` float64 ``[alpha, theta, q, elevator]``."""
        return self._core.states()


def _check_reset_mask(mask: Any, num_envs: int) -> None:
    """The checks and exception types of Gymnasium's ``SyncVectorEnv``."""
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask)}")
    if mask.shape != (num_envs,):
        raise ValueError(f"options['reset_mask'] must have shape ({num_envs},), got {mask.shape}")
    if mask.dtype != np.bool_:
        raise TypeError(f"options['reset_mask'] must have dtype=np.bool_, got {mask.dtype}")
    if not mask.any():
        raise ValueError(
            "options['reset_mask'] must contain at least one True value: nothing would be reset"
        )


__all__ = ["F8StallVectorEnv"]
