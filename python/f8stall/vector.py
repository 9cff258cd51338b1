"""``F8StallVectorEnv``: N F-8 plants stepped in Rust in one call."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from f8stall import _native
from f8stall._initial import draw_initial_states, state_from_options
from f8stall._spec import make_spec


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
    with the lag), written by Rust straight into the array returned (a new one each
    step: nothing is copied after the plant step, and the caller may keep it).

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

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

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
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(
                f"autoreset_mode={mode}: supported are AutoresetMode.NEXT_STEP and SAME_STEP"
            )
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"num_envs={num_envs!r}: must be a positive integer")
        self.plant_spec = make_spec(env_id, kwargs)
        horizon = self.plant_spec.max_episode_steps
        max_steps = horizon if max_episode_steps is None else min(int(max_episode_steps), horizon)
        self._core = _native.VectorCore(
            self.plant_spec, int(num_envs), max_steps, mode == AutoresetMode.SAME_STEP
        )
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        high = self._core.obs_high
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs

    def _refill(self, indices: np.ndarray) -> None:
        draws = [
            draw_initial_states(self.plant_spec, self._rngs[i], self.draws_ahead) for i in indices
        ]
        self._core.push_initial_states([int(i) for i in indices], np.stack(draws))

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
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
        elif not (
            isinstance(mask, np.ndarray)
            and mask.dtype == np.bool_
            and mask.shape == (self.num_envs,)
        ):
            raise ValueError(
                f"reset option reset_mask must be a bool array of shape ({self.num_envs},)"
            )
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
                self._rngs[i], _ = seeding.np_random(seeds[i])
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
        return self._core.observations(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._rngs[0] is None:
            raise RuntimeError("step() before reset(): call reset() first")
        obs, rewards, terminated, truncated, *rest = self._core.step(actions)
        elevator_deg, altitude_m, stepped, hungry, ended = rest
        if hungry.size:
            self._refill(hungry)
        if ended is None:
            return (
                obs,
                rewards,
                terminated,
                truncated,
                {
                    "elevator_deg": elevator_deg,
                    "_elevator_deg": stepped,
                    "altitude_m": altitude_m,
                    "_altitude_m": stepped,
                },
            )
        ended_mask, metrics, final_obs = ended
        step_info = {
            "elevator_deg": elevator_deg,
            "altitude_m": altitude_m,
            **metrics,
        }
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            info: dict[str, Any] = {
                "elevator_deg": elevator_deg,
                "_elevator_deg": stepped,
                "altitude_m": altitude_m,
                "_altitude_m": stepped,
            }
            for key, value in metrics.items():
                info[key] = value
                info["_" + key] = ended_mask
            return obs, rewards, terminated, truncated, info
        # SAME_STEP: what ended is reported under final_*; the top level holds the new
        # episodes' (empty) reset infos for those sub-envs.
        running = stepped & ~ended_mask
        final = np.full(self.num_envs, None, dtype=object)
        for row, i in enumerate(np.flatnonzero(ended_mask)):
            final[i] = final_obs[row]
        final_info = {}
        for key, value in step_info.items():
            final_info[key] = value
            final_info["_" + key] = ended_mask
        info = {
            "elevator_deg": elevator_deg,
            "_elevator_deg": running,
            "altitude_m": altitude_m,
            "_altitude_m": running,
            "final_obs": final,
            "_final_obs": ended_mask,
            "final_info": final_info,
            "_final_info": ended_mask,
        }
        return obs, rewards, terminated, truncated, info

    @property
    def states(self) -> np.ndarray:
        """The plant states ``(N, 4)`` float64 ``[alpha, theta, q, elevator]``."""
        return self._core.states()


__all__ = ["F8StallVectorEnv"]
