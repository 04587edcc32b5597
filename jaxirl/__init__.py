"""jaxirl: JAX-native inverse reinforcement learning with adaptive RBF rewards.

The public API (the documentation's API reference):

- K and the initial reward (host side, scikit-learn): ``select_k``, ``init_rbf``,
  ``init_rbf_info``, ``init_poly``, ``WIDTH_METHODS``.
- The reward (pure JAX): ``reward``, ``features``, ``rbf_features``, ``poly_features``,
  ``RBFParams``, ``PolyParams``, ``pad_rbf``, the Flax module ``RBFReward``, and
  ``load_reward`` for a trained run's reward; reward families ``RewardFamily``,
  ``RBF``, ``POLY`` (``jaxirl.families``).
- The IRL loop (pure JAX): ``make_irl``, ``IRLState``, ``StaticConfig``,
  ``make_hparams``; PPO: ``make_ppo``, ``PPOConfig``, ``default_config``, and one
  update's public pieces ``jaxirl.ppo.make_learner`` (``collect``, ``learn``).
- Methods as values: ``Method``, ``get_method``, ``register_method``
  (``jaxirl.methods``: rbf, poly, gail, airl, bc, nearest).
- The pipeline (host loop over the jitted step): ``RunConfig``, ``jaxirl.pipeline``
  (``run_epochs``, ``train_fresh``), ``jaxirl.scoring`` (``evaluate_policies``),
  ``jaxirl.runs`` (``run``, ``sweep``).
- Evaluation: ``epic_distance``.

Importing it imports ``envs`` first, whose ``_process`` module holds the toolkit's only
process-wide side effects (an XLA flag, brax's import message). The host layer's names
(``RunConfig``, the methods, K and the initial reward, ``load_reward``,
``epic_distance``) load on first use, so importing the pure core (``jaxirl.irl``,
``jaxirl.ppo``, ...) loads neither gymnasium, scikit-learn, the checkpoint code nor
the demonstrations' I/O.
"""

import envs  # noqa: F401  (first: envs/_process.py, the process-wide side effects)
from jaxirl.config import Hparams, StaticConfig, make_hparams
from jaxirl.families import POLY, RBF, RewardFamily
from jaxirl.features import poly_features, rbf_features
from jaxirl.irl import IRLState, make_irl
from jaxirl.ppo import PPOConfig, default_config, make_ppo
from jaxirl.reward import PolyParams, RBFParams, RBFReward, features, pad_rbf, reward

__all__ = [
    "POLY",
    "RBF",
    "WIDTH_METHODS",
    "BanditResult",
    "Hparams",
    "Method",
    "IRLState",
    "PPOConfig",
    "PolyParams",
    "RBFParams",
    "RBFReward",
    "RewardFamily",
    "RunConfig",
    "StaticConfig",
    "default_config",
    "epic_distance",
    "features",
    "get_method",
    "init_poly",
    "init_rbf",
    "init_rbf_info",
    "load_reward",
    "load_reward_params",
    "make_hparams",
    "make_irl",
    "make_ppo",
    "pad_rbf",
    "poly_features",
    "rbf_features",
    "register_method",
    "reward",
    "select_k",
]

_HOST = {"RunConfig": "jaxirl.run_config", "Method": "jaxirl.methods",
         "get_method": "jaxirl.methods", "register_method": "jaxirl.methods",
         "BanditResult": "jaxirl.bandit", "select_k": "jaxirl.bandit",
         "load_reward": "jaxirl.checkpoint", "load_reward_params": "jaxirl.checkpoint",
         "epic_distance": "jaxirl.epic", "WIDTH_METHODS": "jaxirl.widths",
         "init_poly": "jaxirl.widths", "init_rbf": "jaxirl.widths",
         "init_rbf_info": "jaxirl.widths"}


def __getattr__(name: str):
    """The host layer's public names, imported when first asked for."""
    if name in _HOST:
        import importlib

        return getattr(importlib.import_module(_HOST[name]), name)
    raise AttributeError(f"module 'jaxirl' has no attribute {name!r}")
