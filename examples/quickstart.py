"""The Python API in a few lines (the README's first snippet): scaled FERL learns the digit floor.

python examples/quickstart.py     # a few seconds
"""

import gymnasium as gym

import ferl  # noqa: F401  (registers ferl/DigitFloor-v0 and ferl/VisualNavigation-v0)
from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ
from ferl.engine import run

env = gym.make("ferl/DigitFloor-v0")  # or ("ferl/VisualNavigation-v0", n_goals=2)
q = FreeEnergyQ(784, 4, n_hidden=20, scale="sqrt_inputs", seed=0)  # scaled FERL, Z = sqrt(784) = 28
agent = SarsaLambda(q, alpha=0.01 * q.scale, gamma=0.96, lam=0.8, tau0=0.5, tauk=0.01, seed=0)

records = run(agent, env, 6000, seed=0)  # compiled loop: a few seconds
# agent.learn(env, 6000, seed=0)  # the same episodes, in a plain Python loop over any Gymnasium environment
print("mean steps over the last 100 episodes:", records["steps"][-100:].mean())  # 8 is optimal

obs, info = env.reset()
print("Q(s, a):", q.values(obs))  # the 4 actions: 0 N, 1 E, 2 S, 3 W
print("greedy action:", agent.act(obs, tau=0))  # argmax_a Q(s, a); agent.act(obs) draws from the softmax
hidden = q.hidden(obs, 2)  # hidden activations h_k(s, a) (eq. 5)
grad = q.gradient(obs, 2)  # dQ/dtheta as a dict shaped like q.params (eq. 9-10)
shapes = {name: array.shape for name, array in q.params.items()}  # q.params: the live arrays
print(shapes)  # W, U, b_state, b_action, b_hidden
