"""Load a learned run, look at its learning curve with pandas and matplotlib, and play its policy.

    python examples/learning_curve.py [RUN_DIR] [--episodes 3000] [--out curve.png]

Without RUN_DIR it first trains one (``ferl train gridworld --episodes 3000 --out runs/example``, a few
seconds); any directory that ``ferl train`` or a sweep wrote works (``results/NAME/runs/<run>``).
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; drop this line to show the figure in a window

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from ferl.analysis.evaluate import evaluate_run  # noqa: E402
from ferl.experiments.config import resolve_config  # noqa: E402
from ferl.experiments.train import load_run, train  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("run_dir", nargs="?", type=Path)
parser.add_argument("--episodes", type=int, default=3000, help="learning episodes when training a run here")
parser.add_argument("--out", type=Path, default=Path("curve.png"))
args = parser.parse_args()

run_dir = args.run_dir
if run_dir is None:
    run_dir = Path("runs/example")
    train(resolve_config("gridworld", "scaled-ferl", episodes=args.episodes, seed=0), run_dir)

stored = load_run(run_dir)  # config, summary (run.json), records, approximator, env as in learning
print(stored.config.method, stored.config.task, "success:", stored.summary["success"])
greedy = evaluate_run(stored, 20, greedy=True)  # what `ferl evaluate RUN_DIR --greedy` prints
print(f"greedy: goal reached in {greedy.reached_fraction:.0%} of 20, {greedy.mean_steps_to_goal} steps")
obs, info = stored.env.reset()
action = stored.approximator.greedy_action(obs)  # argmax_a Q(s, a), ties to the lowest action

episodes = pd.DataFrame(stored.records)  # episodes.parquet: episode, reward, steps, tau (robot: more)
print(episodes.describe().loc[["mean", "min", "max"]])
window = max(1, len(episodes) // 50)
smooth = episodes[["reward", "steps"]].rolling(window, min_periods=1).mean()
fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
top.plot(episodes["episode"], smooth["reward"])
top.set_ylabel(f"reward ({window}-episode mean)")
bottom.plot(episodes["episode"], smooth["steps"])
bottom.set(ylabel="steps", xlabel="episode")
fig.suptitle(f"{stored.config.method} on the {stored.config.task}, seed {stored.config.seed}")
fig.savefig(args.out, dpi=100)
print("figure written:", args.out)
