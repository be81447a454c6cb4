"""Gymnasium's LunarLander, stepped with less Python around its Box2D solver, exactly.

About a third of a step of Gymnasium's ``LunarLander`` is spent outside the solver: two
scalar draws from ``np_random`` (one ``Generator`` call each), the action space's
``contains`` check, NumPy square roots of Python floats. :class:`FastLunarLander` takes
the same step with the same arithmetic in the same order, so every observation, reward
and ending is Gymnasium's bit for bit (the tests check it against ``gymnasium.make``).
It draws the engines' dispersion from ``np_random`` a block at a time: a ``Generator``
yields the same doubles one at a time or as a block, and ``reset`` rewinds the stream to
just after the draws the episode used, where Gymnasium's own env leaves it.

The engine makes its LunarLander copies so
(:func:`~basil_gp.engine.generic.engine_env`) only where that is known to be exact: the
env is Gymnasium's own ``LunarLander`` class, whose ``step`` is the code copied here
(:func:`copied`; the same in Gymnasium 1.1 to 1.4), and a continuous, windy or rendered
lander takes Gymnasium's ``step``. Importing this module needs Box2D (the ``box2d``
extra).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import inspect
import math
import textwrap
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.lunar_lander import (
    FPS,
    LEG_DOWN,
    MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y_LOCATION,
    SCALE,
    SIDE_ENGINE_AWAY,
    SIDE_ENGINE_HEIGHT,
    SIDE_ENGINE_POWER,
    VIEWPORT_H,
    VIEWPORT_W,
    LunarLander,
)

from ..base.tasks import TaskSpec

# sha256 (first 16 digits) of the statements of LunarLander.step as ast.unparse prints
# them: the code FastLunarLander.step copies (Gymnasium 1.1.1 to 1.4.0; the same digest
# on Python 3.10 to 3.13)
STEP_DIGEST = "f08919be0b2e6bd9"
DRAW_BLOCK = 256  # dispersion draws taken from np_random at a time (two a step)


def step_digest(env_class: Any = LunarLander) -> str:
    """The digest of ``env_class.step``'s statements, formatting and comments aside."""
    source = textwrap.dedent(inspect.getsource(env_class.step))
    function = ast.parse(source).body[0]
    assert isinstance(function, ast.FunctionDef)
    text = "\n".join(ast.unparse(statement) for statement in function.body)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.cache
def copied() -> bool:
    """Whether the installed Gymnasium steps ``LunarLander`` with the code copied here."""
    try:
        return step_digest() == STEP_DIGEST
    except (OSError, TypeError, SyntaxError):  # no source to read
        return False


def make_env(spec: TaskSpec, max_episode_steps: int | None):
    """``gymnasium.make`` of ``spec`` (Gymnasium's LunarLander) with the env made as
    :class:`FastLunarLander`: the same wrappers as :meth:`TaskSpec.make_env`, the same
    keyword arguments and time limit (:meth:`TaskSpec.make_kwargs`).

    Example:
        >>> from basil_gp.base.tasks import get_task
        >>> env = make_env(get_task("LunarLander-v3"), 100)
        >>> type(env.unwrapped).__name__, env.spec.max_episode_steps
        ('FastLunarLander', 100)
    """
    fast = dataclasses.replace(gym.spec(spec.id), entry_point=_fast_lander)
    return gym.make(fast, **spec.make_kwargs(max_episode_steps))


def _fast_lander(**kwargs: Any) -> gym.Env:
    return FastLunarLander(**kwargs)


class FastLunarLander(LunarLander):
    """Gymnasium's ``LunarLander`` whose discrete step (no wind, not rendered) is the
    same step with less Python around the solver."""

    _draws: np.ndarray = np.empty(0)
    _used = 0  # draws of the block taken
    _before: Mapping[str, Any] | None = None  # np_random's state before the block was drawn

    def reset(self, *, seed=None, options=None):
        """Gymnasium's ``reset``; without a seed, ``np_random`` first rewound to just
        after the draws used (a seed makes a new one)."""
        if self._before is not None and seed is None:
            self.np_random.bit_generator.state = self._before
            self.np_random.uniform(-1.0, 1.0, size=self._used)
        self._draws, self._used, self._before = np.empty(0), 0, None
        return super().reset(seed=seed, options=options)

    def _dispersion(self) -> tuple[float, float]:
        """The next two draws of ``np_random.uniform(-1, 1)``."""
        i = self._used
        if i == len(self._draws):  # the block is used up: np_random stands after it
            self._before = self.np_random.bit_generator.state
            self._draws = self.np_random.uniform(-1.0, 1.0, size=DRAW_BLOCK)
            i = 0
        self._used = i + 2
        return float(self._draws[i]), float(self._draws[i + 1])

    def step(self, action):
        """Gymnasium's ``LunarLander.step``: the same operations in the same order."""
        if self.continuous or self.enable_wind or self.render_mode is not None:
            return super().step(action)
        assert self.lander is not None, "You forgot to call reset()"
        if type(action) is not int:
            assert self.action_space.contains(action), f"{action!r} ({type(action)}) invalid "
        elif not 0 <= action < 4:
            raise AssertionError(f"{action!r} ({type(action)}) invalid ")
        lander = self.lander
        tip0, tip1 = math.sin(lander.angle), math.cos(lander.angle)
        side0, side1 = -tip1, tip0
        draw0, draw1 = self._dispersion()
        dispersion0, dispersion1 = draw0 / SCALE, draw1 / SCALE

        m_power = 0.0
        if action == 2:
            m_power = 1.0
            ox = tip0 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2 * dispersion0) + side0 * dispersion1
            oy = -tip1 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2 * dispersion0) - side1 * dispersion1
            position = lander.position
            impulse_pos = (position[0] + ox, position[1] + oy)
            lander.ApplyLinearImpulse(
                (-ox * MAIN_ENGINE_POWER * m_power, -oy * MAIN_ENGINE_POWER * m_power),
                impulse_pos,
                True,
            )
        s_power = 0.0
        if action == 1 or action == 3:
            direction = action - 2
            s_power = 1.0
            ox = tip0 * dispersion0 + side0 * (
                3 * dispersion1 + direction * SIDE_ENGINE_AWAY / SCALE
            )
            oy = -tip1 * dispersion0 - side1 * (
                3 * dispersion1 + direction * SIDE_ENGINE_AWAY / SCALE
            )
            position = lander.position
            impulse_pos = (
                position[0] + ox - tip0 * 17 / SCALE,
                position[1] + oy + tip1 * SIDE_ENGINE_HEIGHT / SCALE,
            )
            lander.ApplyLinearImpulse(
                (-ox * SIDE_ENGINE_POWER * s_power, -oy * SIDE_ENGINE_POWER * s_power),
                impulse_pos,
                True,
            )

        self.world.Step(1.0 / FPS, 6 * 30, 2 * 30)

        pos = lander.position
        vel = lander.linearVelocity
        state = (
            (pos.x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2),
            (pos.y - (self.helipad_y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2),
            vel.x * (VIEWPORT_W / SCALE / 2) / FPS,
            vel.y * (VIEWPORT_H / SCALE / 2) / FPS,
            lander.angle,
            20.0 * lander.angularVelocity / FPS,
            1.0 if self.legs[0].ground_contact else 0.0,
            1.0 if self.legs[1].ground_contact else 0.0,
        )
        shaping = (
            -100 * math.sqrt(state[0] * state[0] + state[1] * state[1])
            - 100 * math.sqrt(state[2] * state[2] + state[3] * state[3])
            - 100 * abs(state[4])
            + 10 * state[6]
            + 10 * state[7]
        )
        reward = 0.0
        if self.prev_shaping is not None:
            reward = shaping - self.prev_shaping
        self.prev_shaping = shaping
        reward -= m_power * 0.30
        reward -= s_power * 0.03

        terminated = False
        if self.game_over or abs(state[0]) >= 1.0:
            terminated = True
            reward = -100.0
        if not lander.awake:
            terminated = True
            reward = +100.0
        return np.array(state, dtype=np.float32), reward, terminated, False, {}
