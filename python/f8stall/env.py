"""``F8StallEnv``: the F-8 Crusader stall-recovery plant of ``f8-plant`` as a Gymnasium env."""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from f8stall import _native
from f8stall._initial import draw_episode, draw_initial_state, state_from_options
from f8stall._spec import make_spec
from f8stall.typing import EpisodeMetrics

TRACE_SAMPLES = 300


class F8StallEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Stall recovery of the F-8 Crusader (Garrard and Jordan 1977; Roncero and
    Balakrishnan): the longitudinal short-period motion at Mach 0.85 and 30,000 ft,
    perturbations from trim. The aircraft starts at a high angle of attack, past the
    stall angle of 23.5 deg for most draws, and the elevator must bring it back to
    trim. The plant is the Rust crate ``f8-plant``: RK4 with the command held over each
    control interval, the elevator saturating at its limit, optionally with a
    first-order actuator lag and a rate limit. One spec (``envs/*.toml``) defines each
    registered id:

    | id | model | actuator |
    |----|-------|----------|
    | ``F8Stall-v0`` | control-affine (the paper's eq. 6) | ideal |
    | ``F8StallFull-v0`` | Garrard-Jordan full model (terms in u) | ideal |
    | ``F8StallLag-v0`` | control-affine | lag, tau 0.05 s, 60 deg/s |
    | ``F8StallRobust-v0`` | control-affine, drawn coefficients, turbulence, sensor noise | ideal |
    | ``F8StallFault-v0`` | control-affine, elevator effectiveness loss | ideal |

    The robustness suite (docs/robustness.md): ``F8StallRobust-v0`` draws each
    episode's coefficients (damping and the nonlinear terms within +-20 %, static
    stability and control power within +-10 %: the derivatives hardest and easiest to
    identify), flies it in moderate Dryden turbulence at 30,000 ft (sigma_w 1.8 m/s,
    L_w = 875 ft, MIL-F-8785C / MIL-HDBK-1797) and shows it through air-data and
    rate-gyro noise (0.1 deg, 0.05 deg, 0.1 deg/s, 1 sigma). ``F8StallFault-v0`` loses
    25 to 75 % of the elevator's effect (battle damage, a partly separated surface)
    from a time drawn in [0, 3] s, while the recovery is under way. The draws come
    from an episode seed that ``reset`` draws from ``np_random`` after the initial
    state; ``reset``'s ``info["plant"]`` names the plant drawn.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the elevator command as a fraction of the elevator
    limit (25 deg by default). The applied command is the action clipped to [-1, 1]
    times the limit; positive is the model's positive u, trailing edge down, which
    pitches the nose down. Non-finite actions raise ``ValueError``, as does any shape
    but ``(1,)`` (a number or 0-d array is taken too).

    ## Observation Space

    ``Box(-high, high, (3,), float32)``: ``[alpha, theta, q]``, angle of attack (rad),
    pitch angle (rad) and pitch rate (rad/s), with ``high`` the divergence bounds
    (60 deg, 90 deg, 200 deg/s). With the actuator lag the elevator position (rad,
    ``high`` = the limit) is appended: shape ``(4,)``.

    ## Rewards

    Minus the paper's cost accumulated over the control interval,
    ``-(1/2) integral (x^T Q x + R u^2) dt`` with ``Q = 0.25 I``, ``R = 1``, integrated
    by the same RK4 as the state; so an undiscounted episode's return is ``-J`` of
    the crate's stall-recovery protocol. A step that diverges also pays
    ``-divergence_penalty`` (100 by default: more than any recovery costs). With
    ``action_repeat=k`` a step's reward is the sum over its k control intervals.
    The ``reward`` keyword adds an L1 variant for learning agents (see Arguments).

    ## Starting State

    ``alpha`` uniform in [10, 35] deg, ``theta`` in [-5, 5] deg, ``q`` in [-5, 5] deg/s
    (the spec's ``initial_state``), drawn from ``np_random``; the elevator at neutral.
    ``reset(options={"alpha0_deg": a})`` starts at alpha = a deg with theta = q = 0 (the
    paper's protocol); ``reset(options={"state": [alpha, theta, q]})`` at any state
    inside the divergence bounds (rad; with the lag optionally a fourth value, the
    elevator position). Unknown or impossible options raise ``ValueError``.

    ## Episode End

    - Termination: the state leaves the divergence bounds (|alpha| > 60 deg,
      |theta| > 90 deg or |q| > 200 deg/s); the observation is clipped into the Box.
    - Truncation: the horizon, ``horizon_s / dt`` steps (3000: 30 s at 0.01 s). The env
      truncates there itself (so ``dt`` and ``horizon_s`` overrides stay right) and
      ``gymnasium.make`` adds a ``TimeLimit`` of the same length.

    ``info`` carries ``elevator_deg`` (the applied deflection) and ``altitude_m`` (the
    altitude change since the start) every step, and at the step that ends the
    episode (termination, or the horizon) the protocol metrics of
    ``f8_plant::protocol``: ``recovered``, ``diverged``, ``cost``,
    ``recovery_time_s`` (None when it does not end in the recovery band),
    ``peak_alpha_deg``, ``time_above_stall_s``, ``altitude_loss_m``,
    ``peak_elevator_deg``, ``time_at_elevator_limit_s``, ``steps``. They are also
    available at any time from ``env.unwrapped.episode_metrics()``.

    ## Arguments

    ```python
    import gymnasium as gym
    import f8stall  # or gym.make("f8stall:F8Stall-v0") without the import

    env = gym.make("F8Stall-v0", dt=0.01, render_mode="rgb_array")
    ```

    - ``dt``: control interval, s (the spec's ``dt_s``; 0.01).
    - ``action_repeat``: control intervals one step holds the action for (1): the
      agent decides every ``action_repeat * dt`` s; the horizon stays in plant time.
    - ``model``: ``"affine"`` or ``"full"``.
    - ``substeps``: RK4 steps per control interval (1).
    - ``horizon_s``: episode length, s (30).
    - ``elevator_limit_deg``: the elevator's saturation (25).
    - ``divergence_penalty``: paid on divergence (100).
    - ``actuator``: ``"ideal"``, ``"lag"`` (with ``tau_s`` and optionally
      ``rate_limit_deg_s``) or a dict ``{"kind": "lag", "tau_s": ..}``.
    - ``uncertainty``, ``turbulence``, ``sensor``, ``fault``: the robustness tables
      (docs/robustness.md), dicts of their fields or None to turn one off; off in the
      first three ids.
    - ``initial_state``, ``divergence``, ``recovery``, ``reward``: dicts of (some of)
      the spec's tables of those names. ``reward={"l1_weight": w}`` is the reward
      variant: each control interval also pays ``w * dt * (|alpha| + |theta| + |q|)``
      (rad, rad/s) at its end, a gradient near trim where the quadratic cost fades;
      ``"tolerance_bonus_per_s": b`` adds ``b * dt`` for each interval that ends
      inside the recovery tolerance (both 0 by default; J and every score stay the
      paper's cost).
    - ``render_mode``: ``"rgb_array"`` (a 400 x 600 picture, no display needed) or
      ``"human"`` (a pygame window).
    - ``max_episode_steps``: gymnasium's own ``TimeLimit``.

    Unknown keywords raise ``TypeError`` listing the valid ones; bad values
    ``ValueError`` naming them.

    ## Version History

    - v0: initial version.
    """

    # Human rendering plays the flight in real time: one frame per step of the
    # registered ids (0.01 s); an instance with other dt or action_repeat has its own.
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        env_id: str = "F8Stall-v0",
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r}: expected one of {self.metadata['render_modes']}"
            )
        self.plant_spec = make_spec(env_id, kwargs)
        self._max_episode_steps = check_max_episode_steps(max_episode_steps)
        self.render_mode = render_mode
        step_s = self.plant_spec.dt_s * self.plant_spec.action_repeat
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / step_s))}
        self._core = _native.EnvCore(
            self.plant_spec, trace_len=TRACE_SAMPLES if render_mode is not None else 0
        )
        high = self._core.obs_high
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._window = None
        self._clock = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        state = None if options is None else state_from_options(self.plant_spec, options)
        episode_seed = None
        if self.plant_spec.stochastic:
            # Every reset draws a state and a seed, given options or not, so that the
            # episodes after it are the same either way (and the vector env's too).
            drawn, episode_seed = draw_episode(self.plant_spec, self.np_random)
            state = drawn if state is None else state
        elif state is None:
            state = draw_initial_state(self.plant_spec, self.np_random)
        limits = [n for n in (_outer_time_limit(self), self._max_episode_steps) if n is not None]
        limit = min(limits) if limits else None
        try:
            obs = self._core.reset(state, limit, episode_seed)
        except ValueError as e:
            raise ValueError(f"reset options {options}: {e}") from None
        if self.render_mode == "human":
            self.render()
        info: dict[str, Any] = {}
        if episode_seed is not None:
            info["plant"] = self.plant()
        return obs, info

    def plant(self) -> dict[str, Any] | None:
        """The plant this episode drew: ``{"seed", "coefficients": {name: value},
        "fault": None or {"kind", "time_s", "value"}}``; None for the nominal ids
        (no robustness tables) and before the first reset."""
        text = self._core.plant_json()
        return None if text is None else json.loads(text)

    @property
    def observed_state(self) -> np.ndarray:
        """The state as the agent measures it (``[sensor]``: delayed, biased, noisy;
        the plant state otherwise); reward, metrics and termination use ``state``."""
        return self._core.observed_state

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        out = self._core.step(action)
        if self.render_mode == "human":
            self.render()
        return out

    @property
    def state(self) -> np.ndarray:
        """The plant state ``[alpha, theta, q, elevator]`` in float64 (rad, rad, rad/s,
        rad; with the ideal actuator the last is the last applied command)."""
        return self._core.state

    def episode_metrics(self) -> EpisodeMetrics:
        """The protocol metrics of the episode so far (``RuntimeError`` before the
        first reset)."""
        return self._core.metrics()  # type: ignore[return-value]

    @property
    def max_episode_steps(self) -> int:
        """Steps in the horizon, ``horizon_s / (dt * action_repeat)`` rounded up (a
        ``max_episode_steps`` or a ``TimeLimit`` may end the episode sooner)."""
        return self._core.horizon_steps

    def __getstate__(self) -> dict[str, Any]:
        # A pygame window does not pickle; a copy opens its own when it renders.
        state = self.__dict__.copy()
        state["_window"] = None
        state["_clock"] = None
        return state

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() without a render_mode: pass render_mode='rgb_array' or 'human' "
                'to gymnasium.make("F8Stall-v0", render_mode=...)'
            )
            return None
        from f8stall.render import draw_frame

        state = self._core.state
        alpha_trace, elevator_trace = self._core.trace()
        frame = draw_frame(
            float(state[0]),
            float(state[1]),
            np.deg2rad(self._core.elevator_deg),
            alpha_trace,
            elevator_trace,
            self.plant_spec.elevator_limit_deg,
            _native.STALL_ALPHA_DEG,
            TRACE_SAMPLES,
        )
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        try:
            import pygame
        except ImportError as e:
            raise gym.error.DependencyNotInstalled(
                'render_mode="human" needs pygame: pip install pygame'
            ) from e
        if self._window is None:
            if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                # No screen to show it on: SDL's dummy driver renders off screen
                # (check_env makes every advertised render mode, headless too).
                os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            pygame.display.init()
            self._window = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
            pygame.display.set_caption(self.plant_spec.id)
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._window.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])

    def close(self) -> None:
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None


def check_max_episode_steps(value: Any) -> int | None:
    """``value`` as a positive int (numpy integers too), or None; ``ValueError`` naming
    it otherwise."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"max_episode_steps={value!r}: must be a positive integer or None")
    return int(value)


def _outer_time_limit(env: F8StallEnv) -> int | None:
    """The ``max_episode_steps`` of a ``TimeLimit`` wrapped around ``env`` and resetting
    it now, if any.

    ``gymnasium.make(id, max_episode_steps=N)`` wraps the env in a ``TimeLimit`` and
    does not tell the env, so the env would not know that the step it returns is the
    episode's last, and its ``info`` would lack the metrics. The wrapper's ``reset`` is
    on the call stack of ``env.reset``: found there, once per episode, the env
    truncates at the same step itself and reports the metrics.
    """
    frame = sys._getframe(2)
    for _ in range(32):
        if frame is None:
            return None
        owner = frame.f_locals.get("self")
        if isinstance(owner, gym.wrappers.TimeLimit) and owner.unwrapped is env:
            return int(owner._max_episode_steps)
        frame = frame.f_back
    return None
