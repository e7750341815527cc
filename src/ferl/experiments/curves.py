"""Learning curves: per-episode records averaged in blocks, as in Figures 4 and 7 (blocks of 100 episodes)."""

from __future__ import annotations

import numpy as np


def block_means(values, block=100):
    """Means of consecutive blocks of ``block`` episodes (a trailing partial block is dropped)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return np.zeros(0)
    if values.size < block:
        return np.array([values.mean()])
    n = values.size // block
    return values[: n * block].reshape(n, block).mean(axis=1)


def plot_learning_curve(records, path, *, title="", block=100):
    """Save a PNG of reward and steps per episode, averaged over blocks of ``block`` episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reward = block_means(records["reward"], block)
    steps = block_means(records["steps"], block)
    x = (np.arange(reward.size) + 1) * min(block, max(len(records["reward"]), 1))
    fig, (ax_r, ax_s) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    ax_r.plot(x, reward, color="tab:red")
    ax_r.set_xlabel("episode")
    ax_r.set_ylabel(f"average reward per {block} episodes")
    ax_s.plot(x, steps, color="tab:blue")
    ax_s.set_xlabel("episode")
    ax_s.set_ylabel(f"average steps per {block} episodes")
    ax_s.set_yscale("log")
    for ax in (ax_r, ax_s):
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
