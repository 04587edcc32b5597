"""The report's figures as PNG files (matplotlib, Agg backend; host side only)."""

from __future__ import annotations

import os
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402


def _save(fig, path):
    tmp = os.path.join(os.path.dirname(path), "." + os.path.basename(path) + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def plot_gap(curves: dict[str, Sequence[float]], path: str, title: str = "") -> None:
    """Feature-matching gap ``||mu_E - mu_R||`` per epoch, one line per run."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for label, gaps in curves.items():
        ax.plot(np.arange(1, len(gaps) + 1), gaps, marker="o", ms=3, label=label)
    ax.set_xlabel("epoch")
    ax.set_ylabel(r"$\|\mu_E - \mu_R\|$")
    ax.set_title(title or "feature-matching gap")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def plot_widths(
    initial: np.ndarray, final: np.ndarray, path: str, method: str = ""
) -> None:
    """Kernel widths per centre (standardised units), initial and final."""
    k = len(final)
    fig, ax = plt.subplots(figsize=(4.5, 3))
    x = np.arange(k)
    ax.bar(x - 0.2, initial, 0.4, label="initial")
    ax.bar(x + 0.2, final, 0.4, label="final")
    ax.set_xticks(x, [f"c{i}" for i in x])
    ax.set_ylabel(r"width $\sigma_i$ (standardised)")
    ax.set_title(f"kernel widths ({method})" if method else "kernel widths")
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_reward_progression(
    env: str | envs.EnvSpec, reward_on_slice: Sequence[np.ndarray], epochs: Sequence[int], path: str
) -> None:
    """The learned reward on the 2-D slice at several epochs (small multiples)."""
    spec = envs.get_spec(env)
    _, xs, ys, (xl, yl) = spec.obs_slice()
    n = len(reward_on_slice)
    fig, axes = plt.subplots(
        1, n, figsize=(2.6 * n, 2.8), squeeze=False, layout="constrained"
    )
    for ax, r, e in zip(axes[0], reward_on_slice, epochs):
        ax.pcolormesh(xs, ys, r, shading="auto", cmap="viridis")
        ax.set_title(f"epoch {e}", fontsize=9)
        ax.set_xlabel(xl, fontsize=8)
    axes[0][0].set_ylabel(yl, fontsize=8)
    fig.suptitle(f"learned reward progression ({spec.name})", fontsize=10)
    _save(fig, path)


def plot_expert_vs_learned(
    env: str | envs.EnvSpec,
    true_on_slice: np.ndarray,
    learned_on_slice: np.ndarray,
    expert_obs: np.ndarray,
    path: str,
) -> None:
    """True (state) reward beside the learned one on the 2-D slice, expert states over."""
    spec = envs.get_spec(env)
    _, xs, ys, (xl, yl) = spec.obs_slice()
    ex, ey = spec.slice_coordinates(expert_obs)
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.4), layout="constrained")
    for ax, r, title in zip(axes, (true_on_slice, learned_on_slice), ("true", "learned")):
        m = ax.pcolormesh(xs, ys, r, shading="auto", cmap="viridis")
        fig.colorbar(m, ax=ax)
        ax.scatter(ex, ey, s=1, c="w", alpha=0.3)
        ax.set_xlim(xs[0], xs[-1])
        ax.set_ylim(ys[0], ys[-1])
        ax.set_title(f"{title} reward", fontsize=10)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
    fig.suptitle(f"expert vs learned reward ({spec.name}); dots: expert states", fontsize=10)
    _save(fig, path)
