"""The IRL loop as a pure step: one epoch, then a sweep of two width methods.

    python docs/examples/irl_step.py   # under a minute on a CPU

``make_irl`` closes over a hashable ``StaticConfig`` (what fixes shapes and loop
lengths) and a reward family; ``Hparams`` are traced, so configurations stack and one
compiled step trains them all.
"""

import jax

import jaxirl
from jaxirl.demos import expert_states
from jaxirl.experts import make_demos
from jaxirl.pipeline import run_epochs, stack

env = "seals/CartPole-v0"
states = expert_states(make_demos(env, demonstrator="scripted", episodes=10))

# Each epoch: 5 warm-started PPO updates on the current reward, a rollout of 16 envs x
# 200 steps from fresh resets, one optax step on the feature-matching loss.
ppo_cfg = jaxirl.default_config(env, warm_start=True, num_updates=5)
cfg = jaxirl.StaticConfig(env_name=env, ppo=ppo_cfg, rollout_envs=16,
                          rollout_steps=200)
irl = jaxirl.make_irl(cfg, jaxirl.RBF)  # or jaxirl.POLY, or a family of your own

params = jaxirl.init_rbf(states, 3, "learned", seed=0)
hp = jaxirl.make_hparams(lr=1.0, learn_widths=True)
state = irl.init(jax.random.key(0), params, hp)
state, metrics = jax.jit(irl.step)(state, states)  # one epoch
print(f"gap ||mu_E - mu_R|| {float(metrics['gap']):.4f}, rollout return "
      f"{float(metrics['rollout_return']):.1f}")

# A sweep: width methods differ only in their initial parameters and in the width
# gradient mask (Hparams), so their states stack and one compiled step trains both.
methods = ("cluster", "learned")
keys = jax.random.split(jax.random.key(1), len(methods))
stacked = stack([
    irl.init(key, jaxirl.init_rbf(states, 3, m, seed=0),
             jaxirl.make_hparams(lr=1.0, learn_widths=m == "learned"))
    for key, m in zip(keys, methods)
])
final, metrics = run_epochs(irl.step, stacked, states, epochs=2)  # host epoch loop
print("gap per epoch and width method:", metrics["gap"].round(4).tolist())
