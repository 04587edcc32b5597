"""A whole run from Python: what ``python -m jaxirl.train`` does, at a small size.

    python docs/examples/run.py   # under a minute on a CPU; writes runs/example

The budgets here are far below the defaults (which are the environment spec's), so
the numbers say little; the run directory has every file a full run writes.
"""

import numpy as np

import jaxirl
from jaxirl import runs
from jaxirl.run_config import RunConfig

cfg = RunConfig(
    env="seals/CartPole-v0",
    demonstrator="scripted",  # the spec's hand-written controller: no expert to train
    epochs=2,
    ppo_updates=10,
    eval_episodes=10,
    controls=False,  # skip the constant- and random-reward controls
    baseline=False,  # and the polynomial baseline
    out="runs/example",
).resolved()  # every None field filled from the environment's spec
row = runs.run(cfg, progress=False)  # also written as runs/example/table_row.json

print(f"K = {row['k']}, fresh policy's return "
      f"{row['returns']['learned_reward_policy']['mean']:.1f}, normalised "
      f"{row['normalised']['learned_reward_policy']:.3f}")

reward_fn = jaxirl.load_reward("runs/example")  # the learned reward, a pure function
print("reward of three states:", reward_fn(np.zeros((3, 4), np.float32)))
