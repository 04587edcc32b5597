"""The gymnasium side: parity checks of the ports and evaluation in the originals.

This and its wrappers (``envs/gymnasium_wrappers.py``, seals' variants) are the only
stateful environment code and the only modules of ``envs`` and ``jaxirl`` that import
gymnasium (``import envs`` does not). It copies a JAX physical state into the gymnasium
original (``env.unwrapped.state``), steps both on the same actions and reports the
differences; and it runs JAX policies (functions ``obs [N, d] -> actions [N, ...]``) in
the originals, N episodes in lockstep so the policy is called once per time step on a
fixed-shape batch (one compilation).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

import envs as jenvs
from brax.envs.base import Env

from envs.spec import is_discrete

Policy = Callable[[np.ndarray], np.ndarray]


def make_gymnasium(env: str | jenvs.EnvSpec, *, time_limit: bool = True) -> gym.Env:
    """The gymnasium original of ``env`` (with its time limit unless told not).

    Raises:
      ValueError: for an unknown environment or one without a gymnasium original.
    """
    spec = jenvs.get_spec(env)
    if spec.gym_id is None:
        raise ValueError(f"{spec.name} has no gymnasium original")
    limit = spec.time_limit if time_limit else None
    out = gym.make(spec.gym_id, max_episode_steps=limit, disable_env_checker=True)
    return out if spec.gym_wrapper is None else spec.gym_wrapper(out)


def _gym_action(env: Env, action: np.ndarray):
    """One row of a JAX policy's actions as the gymnasium original takes it."""
    if is_discrete(env):
        return int(action)
    return np.asarray(action, np.float32).reshape(env.action_size)


class StepParity(NamedTuple):
    """Largest differences between one port step and one gymnasium step, per state."""

    obs_abs: np.ndarray  # [N] max |obs_port - obs_gym|
    obs_rel: np.ndarray  # [N] max |diff| / max(1, |obs_gym|)
    reward_rel: np.ndarray  # [N] |diff| / max(1, |reward_gym|)
    terminated_equal: np.ndarray  # [N] bool
    gym_obs: np.ndarray  # [N, d]
    gym_terminated: np.ndarray  # [N] bool


def _parity(p_obs, p_rew, p_term, g_obs, g_rew, g_term) -> StepParity:
    """``StepParity`` of the port's and gymnasium's obs ``[N, d]``, reward ``[N]`` and
    terminated ``[N]``."""
    g_obs, g_rew = np.asarray(g_obs, np.float64), np.asarray(g_rew, np.float64)
    g_term = np.asarray(g_term, bool)
    diff = np.abs(np.asarray(p_obs, np.float64) - g_obs)
    return StepParity(
        obs_abs=diff.max(-1),
        obs_rel=(diff / np.maximum(1.0, np.abs(g_obs))).max(-1),
        reward_rel=np.abs(np.asarray(p_rew) - g_rew) / np.maximum(1, np.abs(g_rew)),
        terminated_equal=np.asarray(p_term, bool) == g_term,
        gym_obs=g_obs,
        gym_terminated=g_term,
    )


def step_parity(name: str, states: np.ndarray, actions: np.ndarray) -> StepParity:
    """Steps the port (vmapped, one call) and gymnasium once from each state.

    Args:
      name: environment name.
      states: ``[N, d_phys]`` physical states (``pipeline_state`` layout).
      actions: ``[N, a]`` floats (continuous) or ``[N]`` ints (discrete).

    Returns:
      A ``StepParity`` of per-state differences.
    """
    env = jenvs.make(name)
    states = np.asarray(states, np.float32)
    reset = env.reset(jax.random.key(0))

    def one(s, a):
        return env.step(reset.replace(pipeline_state=s), a)

    port = jax.jit(jax.vmap(one))(jnp.asarray(states), jnp.asarray(actions))
    gym_env = make_gymnasium(name)
    gym_env.reset(seed=0)
    g_obs, g_rew, g_term = [], [], []
    for s, a in zip(states, np.asarray(actions)):
        gym_env.unwrapped.state = np.asarray(s, np.float64)
        if hasattr(gym_env.unwrapped, "steps_beyond_terminated"):
            gym_env.unwrapped.steps_beyond_terminated = None
        o, r, term, _, _ = gym_env.step(_gym_action(env, a))
        g_obs.append(o)
        g_rew.append(r)
        g_term.append(term)
    gym_env.close()
    p_term = np.asarray(port.done) > 0
    return _parity(port.obs, port.reward, p_term, g_obs, g_rew, g_term)


def resynced_parity(name: str, seed: int, steps: int) -> StepParity:
    """Random play in the port, each step replayed in gymnasium from the port's state.

    The port plays ``spec.random_actions`` from its own resets, episode after episode
    (each ends at termination or at the spec's time limit), for ``steps`` steps in all.
    Before every step the port's ``pipeline_state`` is copied into the original
    (``env.unwrapped.state``, float64) and both take the same action, so each step is
    compared from the same state along trajectories the port really visits, with no
    drift carried over.

    Args:
      name: environment name (one with a gymnasium original).
      seed: seeds the actions, the port's resets and gymnasium's.
      steps: total steps over all episodes.

    Returns:
      A ``StepParity`` with one row per step (``[steps]``).
    """
    spec = jenvs.get_spec(name)
    env = jenvs.make(name)
    rng = np.random.default_rng(seed)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    key = jax.random.key(seed)
    gym_env = make_gymnasium(name, time_limit=False)
    actions = spec.random_actions(rng, steps)
    rows = {k: [] for k in ("p_obs", "p_rew", "p_term", "g_obs", "g_rew", "g_term")}
    state, t, episode = None, 0, 0
    for a in actions:
        if state is None:
            key, sub = jax.random.split(key)
            state, t = reset(sub), 0
            gym_env.reset(seed=seed + episode)
            episode += 1
        gym_env.unwrapped.state = np.asarray(state.pipeline_state, np.float64)
        if hasattr(gym_env.unwrapped, "steps_beyond_terminated"):
            gym_env.unwrapped.steps_beyond_terminated = None
        o, r, term, _, _ = gym_env.step(_gym_action(env, a))
        state, t = step(state, jnp.asarray(a)), t + 1
        for k, v in zip(rows, (state.obs, state.reward, state.done > 0, o, r, term)):
            rows[k].append(np.asarray(v))
        if bool(state.done) or t == spec.time_limit:
            state = None
    gym_env.close()
    return _parity(*rows.values())


def episode_parity(
    name: str, seed: int, steps: int, tol: float = 1e-4
) -> tuple[int, np.ndarray]:
    """Runs one episode of random actions in both from the same start state.

    The states are synchronised once, at the start; afterwards each side integrates on
    its own (float32 port, float64 gymnasium), so they drift apart.

    Returns:
      ``(steps_within_tol, max_abs_obs_diff [T])``: how many leading steps keep every
      observation within ``tol``, and the per-step largest observation difference, up to
      ``steps`` or the first termination.
    """
    rng = np.random.default_rng(seed)
    env = jenvs.make(name)
    state = env.reset(jax.random.key(seed))
    step = jax.jit(env.step)
    gym_env = make_gymnasium(name, time_limit=False)
    gym_env.reset(seed=seed)
    gym_env.unwrapped.state = np.asarray(state.pipeline_state, np.float64)
    diffs = []
    for _ in range(steps):
        a = jenvs.get_spec(name).random_actions(rng, 1)[0]
        state = step(state, jnp.asarray(a))
        o, _, term, _, _ = gym_env.step(_gym_action(env, a))
        diffs.append(float(np.abs(np.asarray(state.obs, np.float64) - o).max()))
        if term or bool(state.done):
            break
    gym_env.close()
    diffs = np.asarray(diffs)
    bad = np.nonzero(diffs > tol)[0]
    return (int(bad[0]) if bad.size else len(diffs)), diffs


class Episodes(NamedTuple):
    """Episodes from the gymnasium original, as ragged lists (one array per episode)."""

    observations: list  # [T_i + 1, d] (the final observation included)
    actions: list  # [T_i, ...]
    rewards: list  # [T_i]
    terminations: list  # [T_i] bool
    truncations: list  # [T_i] bool

    @property
    def returns(self) -> np.ndarray:
        return np.array([r.sum() for r in self.rewards])


def run_episodes(
    name: str,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    max_steps: int | None = None,
) -> Episodes:
    """Runs a batch policy in ``episodes`` gymnasium originals in lockstep.

    Args:
      name: environment name.
      policy: ``obs [episodes, d] -> actions [episodes, ...]``, called once per step on
        the whole batch (finished episodes' rows are ignored).
      episodes: number of episodes, one env each, env i seeded ``seed + i``.
      seed: base seed.
      max_steps: an episode length shorter than the time limit (e.g. 200-step
        demonstrations); None: the environment's time limit.

    Returns:
      ``Episodes`` with each episode's observations, actions, rewards and flags.
    """
    env = jenvs.make(name)
    gym_envs = [make_gymnasium(name) for _ in range(episodes)]
    obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(gym_envs)])
    limit = max_steps or jenvs.get_spec(name).time_limit
    # Copies: ``obs`` is overwritten row by row below, and a view would turn every
    # episode's first recorded observation into its last.
    traj = [dict(o=[ob.copy()], a=[], r=[], te=[], tr=[]) for ob in obs]
    active = np.ones(episodes, bool)
    for t in range(limit):
        acts = np.asarray(policy(obs.astype(np.float32)))
        for i in np.nonzero(active)[0]:
            o, r, te, tr, _ = gym_envs[i].step(_gym_action(env, acts[i]))
            tr = tr or (t + 1 == limit)
            d = traj[i]
            d["o"].append(o)
            d["a"].append(acts[i])
            d["r"].append(r)
            d["te"].append(te)
            d["tr"].append(tr and not te)
            obs[i] = o
            if te or tr:
                active[i] = False
        if not active.any():
            break
    for e in gym_envs:
        e.close()
    return Episodes(
        observations=[np.asarray(d["o"], np.float32) for d in traj],
        actions=[np.asarray(d["a"]) for d in traj],
        rewards=[np.asarray(d["r"], np.float64) for d in traj],
        terminations=[np.asarray(d["te"], bool) for d in traj],
        truncations=[np.asarray(d["tr"], bool) for d in traj],
    )


def evaluate_policy(
    name: str, policy: Policy, episodes: int = 100, seed: int = 0
) -> np.ndarray:
    """Returns ``[episodes]`` true returns of ``policy`` in the gymnasium original."""
    return run_episodes(name, policy, episodes, seed).returns


def as_numpy_policy(
    policy: Callable[..., jax.Array], params, key: jax.Array | None = None
) -> Policy:
    """A host callable ``np obs [N, d] -> np actions`` from a pure JAX policy.

    Args:
      policy: ``policy(params, obs [N, d]) -> actions`` (greedy), or with ``key``
        ``policy(params, obs, key)`` (sampled); pass it jitted (one jitted function
        for many parameter sets compiles once).
      params: the policy's parameters (put on the device once).
      key: None for a greedy policy; else the first key of the stream a stochastic
        policy draws from, split on the host at each call (the only mutable state).
    """
    params = jax.device_put(jax.device_get(params))  # a transfer, not a program
    fn = policy
    stream = [key]

    def numpy_policy(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        if stream[0] is None:
            return np.asarray(fn(params, obs))
        stream[0], sub = jax.random.split(stream[0])
        return np.asarray(fn(params, obs, sub))

    return numpy_policy
