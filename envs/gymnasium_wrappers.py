"""gymnasium wrappers that turn an original into a variant the ports copy (seals').

The specs' ``gym_wrapper`` (``envs/spec.py``) for the fixed-horizon variants, applied by
``envs.gymnasium_adapter.make_gymnasium`` to ``gym.make(gym_id)``. gymnasium is
imported here and in the adapter only, so ``import envs`` does not load it; the ports
(``envs/cartpole.py``, ``envs/mountain_car.py``) import this module when an original is
made.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class FixedHorizonCartPole(gym.Wrapper):
    """seals/CartPole-v0 on gymnasium's CartPole-v1 physics (for evaluation), as
    seals 0.2.1's ``FixedHorizonCartPole`` steps it.

    Never terminated; after every step the pole's angle is wrapped into ``[-pi, pi)``
    in the state; reward 1.0 while ``|x| < 2.4`` and ``|theta| < 12`` degrees, else
    0.0; float32 observations; the time limit (500) comes from ``gym.make(...,
    max_episode_steps=500)``. The "stepped past termination" bookkeeping is cleared
    each step.
    """

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs.astype(np.float32), info

    def step(self, action):
        base = self.env.unwrapped
        base.steps_beyond_terminated = None
        _, _, _, truncated, info = self.env.step(action)
        state = np.array(base.state, np.float64)
        state[2] = (state[2] + np.pi) % (2 * np.pi) - np.pi
        base.state = state
        ok = (abs(state[0]) < base.x_threshold
              and abs(state[2]) < base.theta_threshold_radians)
        return state.astype(np.float32), 1.0 if ok else 0.0, False, truncated, info


class FixedHorizonMountainCar(gym.Wrapper):
    """seals/MountainCar-v0 on gymnasium's MountainCar-v0 physics (for evaluation).

    seals' ``AbsorbAfterDoneWrapper`` with float32 observations: once the goal is
    reached the action is ignored, the goal observation repeats and the reward is 0;
    never terminated; truncated after ``env.spec.max_episode_steps`` (200) wrapper
    steps, counted here because the inner ``TimeLimit`` stops seeing steps at the goal.
    Absorption is read off the physical state (at the goal), the same thing in every
    episode, so a state copied into ``env.unwrapped.state`` behaves as in the port.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        spec = getattr(env, "spec", None)
        self._limit = None if spec is None else spec.max_episode_steps
        self._steps = 0

    def reset(self, **kwargs):
        self._steps = 0
        obs, info = self.env.reset(**kwargs)
        return obs.astype(np.float32), info

    def step(self, action):
        self._steps += 1
        base = self.env.unwrapped
        position, velocity = base.state
        if position >= base.goal_position and velocity >= base.goal_velocity:
            obs, reward, info = np.array(base.state, np.float32), 0.0, {}
        else:
            obs, reward, _, _, info = self.env.step(action)
        truncated = self._limit is not None and self._steps >= self._limit
        return obs.astype(np.float32), reward, False, truncated, info
