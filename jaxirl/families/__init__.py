"""Reward families: the interface (``base.RewardFamily``), the built-in RBF,
polynomial and MLP (AIRL's state reward) families, a state family with a learned
action cost (``action_cost``), and the lookup from a name or a
parameter pytree to its family."""

from __future__ import annotations

from jaxirl.families.action_cost import ACTION_COST, ActionCostParams, on_states
from jaxirl.families.base import RewardFamily
from jaxirl.families.mlp import MLP_REWARD, MLPParams
from jaxirl.families.poly import POLY, PolyParams
from jaxirl.families.rbf import RBF, RBFParams
from jaxirl.families.registry import family_of, get_family, register_family

for _built_in in (RBF, POLY, MLP_REWARD, ACTION_COST):
    register_family(_built_in)
del _built_in

__all__ = [
    "ACTION_COST",
    "ActionCostParams",
    "MLP_REWARD",
    "MLPParams",
    "POLY",
    "RBF",
    "PolyParams",
    "RBFParams",
    "RewardFamily",
    "family_of",
    "get_family",
    "on_states",
    "register_family",
]
