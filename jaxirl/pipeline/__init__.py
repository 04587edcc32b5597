"""The IRL pipeline: from a resolved ``RunConfig`` to trained, evaluated rewards.

Both commands run this, a single run being a sweep of one::

    data = load_data(cfg)                               # demonstrations (host)
    machine = make_machine(cfg, RBF)                    # the compiled IRL step
    states = stack([machine.init(key, params, hp) for ...])
    final, metrics = run_epochs(machine.irl.step, states, data.expert, cfg.epochs)
    fresh = train_fresh(machine, cfg, final.reward_params, seeds, data.expert)
    returns = scoring.evaluate_policies(machine, fresh.ppo_state, cfg.eval_episodes,
                                        "fresh")

``run_epochs`` is the one host loop over IRL epochs: one call of the jitted step per
epoch (per chunk of configurations), callbacks between calls (progress bars,
checkpoints), metrics gathered on the host. Everything here returns values; the run
directory and the tables are written by ``jaxirl.outputs``, the scores by
``jaxirl.scoring``. ``cfg`` is a resolved ``jaxirl.run_config.RunConfig`` throughout
(read, not imported: the config sits above the pipeline, since it reads the methods'
defaults).

One module a concern, their names all here: ``data`` (the demonstrations and what the
reward is built from), ``machine`` (the compiled step of a method), ``loop`` (stacked
configurations, the epoch loop, the stopping rules and the fresh policies).
"""

from jaxirl.pipeline.data import (
    RunData,
    bandit_standardiser,
    check_action_cost,
    demos_path,
    load_data,
    reward_family,
    reward_model,
    reward_standardiser,
    episode_steps,
    run_data,
)
from jaxirl.pipeline.loop import (
    EpochCallback,
    chunk_step,
    fresh_stopper,
    index,
    irl_stopper,
    plateau_stopper,
    run_epochs,
    stack,
    train_fresh,
)
from jaxirl.pipeline.machine import (
    Machine,
    irl_init,
    jitted_init,
    make_machine,
    run_hparams,
    shapes,
    static_config,
    with_demonstrations,
)

__all__ = [
    "EpochCallback",
    "Machine",
    "RunData",
    "bandit_standardiser",
    "check_action_cost",
    "chunk_step",
    "demos_path",
    "fresh_stopper",
    "index",
    "irl_init",
    "irl_stopper",
    "jitted_init",
    "load_data",
    "make_machine",
    "plateau_stopper",
    "reward_family",
    "reward_model",
    "reward_standardiser",
    "episode_steps",
    "run_data",
    "run_epochs",
    "run_hparams",
    "shapes",
    "stack",
    "static_config",
    "train_fresh",
    "with_demonstrations",
]
