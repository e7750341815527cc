"""Your own environment: scaled FERL learns CartPole from binarised observations.

    python examples/cartpole.py     # about 5 s

The learners expect binary (or [0, 1]) inputs, like the paper's images: ``SarsaLambda.learn`` warns about
CartPole's raw Box of floats. ``ferl.wrappers.BinnedObservation`` cuts each of the 4 values into 8 equal bins
between the bounds given (CartPole's own are infinite for the velocities) and sets one input per value: 32
binary inputs, 4 of them on. ``SarsaLambda.learn`` runs the Python loop, one compiled call per step.
"""

import gymnasium as gym
import numpy as np

from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ
from ferl.wrappers import BinnedObservation

# x, x velocity, pole angle, pole angular velocity: outside these bounds a value counts in the end bin
env = BinnedObservation(gym.make("CartPole-v1"), 8, low=[-2.4, -3, -0.21, -3.5], high=[2.4, 3, 0.21, 3.5])
q = FreeEnergyQ(32, 2, n_hidden=20, scale="sqrt_inputs", seed=0)
agent = SarsaLambda(q, alpha=0.01 * q.scale, gamma=0.95, lam=0.8, tau0=1.0, tauk=0.01, seed=0)
records = agent.learn(env, 500, seed=0)  # the Python loop: CartPole's own steps are most of its time

steps = np.array([r["steps"] for r in records])  # CartPole's reward is 1 per step: steps = return
for start in range(0, len(steps), 100):
    print(f"episodes {start:4d}-{start + 99:4d}: {steps[start : start + 100].mean():6.1f} steps balanced")

greedy = []  # the learned policy without exploration: agent.act(obs, tau=0) is argmax_a Q(s, a)
for _ in range(5):
    obs, _ = env.reset()
    done, n = False, 0
    while not done:
        obs, _, terminated, truncated, _ = env.step(agent.act(obs, tau=0))
        done, n = terminated or truncated, n + 1
    greedy.append(n)
print("greedy policy, steps balanced in 5 episodes:", greedy)
