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
    """seals/CartPole-v0 on gymnasium's CartPole-v1 physics (for evaluation).

    Never terminated; reward 1.0 while the pole is upright and the cart in bounds, else
    0.0; the time limit (500) comes from ``gym.make(..., max_episode_steps=500)``.
    As seals does, the "stepped past termination" bookkeeping is cleared each step.
    """

    def step(self, action):
        self.env.unwrapped.steps_beyond_terminated = None
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, 0.0 if terminated else 1.0, False, truncated, info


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
