"""Registries refuse a taken name unless asked to replace it (environments, methods,
reward families), with one line that says how."""

import dataclasses

import pytest

import envs
from envs import registry
from jaxirl import families
from jaxirl.errors import UserError
from jaxirl.methods import base, get_method, register_method


def test_environment_name_taken(monkeypatch):
    monkeypatch.setattr(registry, "_SPECS", dict(registry._SPECS))
    mine = dataclasses.replace(envs.get_spec("Pendulum-v1"), time_limit=50)
    with pytest.raises(ValueError, match="already registered") as err:
        envs.register(mine)
    assert "\n" not in str(err.value) and "replace=True" in str(err.value)
    assert envs.get_spec("Pendulum-v1").time_limit == 200  # unchanged
    assert envs.register(mine, replace=True) is mine
    assert envs.get_spec("Pendulum-v1").time_limit == 50


def test_family_members_register_once():
    # a family's members are made when first named: naming one twice is no clash
    assert envs.get_spec("reach/d3") is envs.get_spec("reach/d3")
    assert envs.get_spec("random/7") is envs.get_spec("random/7")


def test_method_name_taken(monkeypatch):
    monkeypatch.setattr(base, "_METHODS", dict(base._METHODS))
    rbf = get_method("rbf")
    mine = dataclasses.replace(rbf, label="my rbf")
    with pytest.raises(UserError, match="already registered") as err:
        register_method(mine)
    assert "\n" not in str(err.value)
    assert get_method("rbf") is rbf
    register_method(mine, replace=True)
    assert get_method("rbf").label == "my rbf"


def test_family_name_taken(monkeypatch):
    monkeypatch.setattr(families.registry, "_FAMILIES", dict(families.registry._FAMILIES))
    mine = families.RBF._replace(report=lambda p: {})
    with pytest.raises(ValueError, match="already registered"):
        families.register_family(mine)
    assert families.get_family("rbf") is families.RBF
    families.register_family(mine, replace=True)
    assert families.get_family("rbf") is mine


def test_summary_shows_a_policy_it_has_no_label_for():
    from jaxirl.outputs import format_summary

    row = {"env": "CartPole-v1", "label": "mine", "method": "mine",
           "scored_policy": "my_policy", "final_gap": None,
           "returns": {"expert": {"mean": 500.0, "std": 0.0},
                       "my_policy": {"mean": 400.0, "std": 1.0},
                       "random_policy": {"mean": 20.0, "std": 1.0}},
           "normalised": {"my_policy": 0.8}}
    text = format_summary(row)
    assert "my policy" in text and "400.0 ± 1.0" in text and "0.800" in text
