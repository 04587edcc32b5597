"""A method of your own: one ``Method`` value, registered, run by the unchanged harness.

    python docs/examples/custom_method.py   # under a minute on a CPU; runs/example-rbf2

``rbf2`` is feature matching with an RBF reward of exactly two centres and one fixed
width (no bandit, nothing learned but the weights), scored, like ``rbf``, by a fresh
policy trained on its final reward. Registered, it is also ``--method rbf2`` of
``python -m jaxirl.train`` and ``--methods rbf2`` of ``python -m jaxirl.sweep`` in this
process.
"""

import jaxirl
from jaxirl import pipeline, runs
from jaxirl.methods import Method, Setup
from jaxirl.methods.rbf import learned_reward
from jaxirl.methods.shared import initial_states
from jaxirl.run_config import RunConfig


def setup(cfg, data, seeds=None) -> Setup:
    """The compiled IRL step and the initial state (states stacked over ``seeds``)."""
    machine = pipeline.make_machine(cfg, jaxirl.RBF)  # memoised: shared compilations
    params = jaxirl.init_rbf(data.fit_obs, 2, "fixed", cfg.seed)
    hp = pipeline.run_hparams(cfg, learn_widths=False)
    state = initial_states(lambda key: machine.init(key, params, hp), cfg, seeds)
    return Setup(machine, state, data.expert, row={"k": 2, "width_method": "fixed"})


RBF2 = jaxirl.register_method(Method(
    name="rbf2", label="RBF, two centres, fixed width", short="RBF2",
    scored_policy="learned_reward_policy",  # a fresh PPO policy on the final reward
    setup=setup, learned_reward=learned_reward, features="rbf",
))

cfg = RunConfig(env="seals/CartPole-v0", method="rbf2", demonstrator="scripted",
                epochs=2, ppo_updates=10, eval_episodes=10, controls=False,
                baseline=False, out="runs/example-rbf2").resolved()
row = runs.run(cfg, progress=False)
print(row["label"], "->", row["scored_policy"],
      f"{row['returns'][row['scored_policy']]['mean']:.1f}")
