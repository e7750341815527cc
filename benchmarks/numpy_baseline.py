"""The plain NumPy implementation that ``bench.py`` measures ferl's compiled engine against.

Gradient-descent Sarsa(lambda) written the obvious way, one Python-level step at a time, straight from
the paper: dense parameter and trace arrays, Q(s, .) and grad Q(s_t, a_t) recomputed from the dense state
vector at every step under the current parameters, e <- gamma*lambda*e + grad Q (eq. 3 / 9), theta <- theta +
alpha*delta*e (eq. 1 / 7) with delta = r + gamma*Q(s', a') - Q(s, a) (eq. 2 / 8), the free-energy values
-F/Z in closed form (eq. 4-6, 10) or the NNRL network (eq. 15), and softmax actions (eq. 13) at the
temperature of eq. 14 drawn with one ``rng.random()`` by inverse CDF over the actions in index order.

It drives the same Gymnasium environments through ``reset``/``step``, and copies its parameters, its
hyper-parameters and its policy random generator from a fresh :class:`ferl.agents.SarsaLambda`, so on the same
environment seed it produces the same episodes as ``ferl.engine.run`` (``bench.py`` checks this on the first
few hundred steps). The robot task's observation is read through ``sparse_observation()`` into a dense float64
vector: the Gymnasium ``Box`` observation is float32 and rounds the three proximity values, which the learner
sees in float64.
"""

from __future__ import annotations

import copy
import math

import numpy as np

FREE_ENERGY = 0  # the two learners written out here: the paper's free energy and its sigmoid network
NEURAL_NET = 1


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


class DenseSarsa:
    """Sarsa(lambda) on dense NumPy arrays, for a free-energy (``kind=0``) or neural-net (``1``) learner."""

    def __init__(self, kind, params, scale, *, alpha, gamma, lam, tau0, tauk, rng, episode=0):
        self.kind = kind
        self.params = {name: np.array(value, dtype=np.float64) for name, value in params.items()}
        self.scale = float(scale)
        self.alpha, self.gamma, self.lam, self.tau0, self.tauk = alpha, gamma, lam, tau0, tauk
        self.rng = rng
        self.episode = episode

    @classmethod
    def from_agent(cls, agent):
        """A copy of a :class:`ferl.agents.SarsaLambda`: its parameters, settings and random stream."""
        from ferl.approximators import FreeEnergyQ, NeuralNetQ

        model = agent.approximator
        if type(model) is FreeEnergyQ and not model.learns_scale:
            kind = FREE_ENERGY
        elif type(model) is NeuralNetQ and model.activation == "sigmoid":
            kind = NEURAL_NET
        else:
            raise ValueError(f"the NumPy baseline implements the paper's three methods only, not {model!r}")
        return cls(
            kind,
            model.params,
            model.scale,
            alpha=agent.alpha,
            gamma=agent.gamma,
            lam=agent.lam,
            tau0=agent.tau0,
            tauk=agent.tauk,
            rng=copy.deepcopy(agent.rng),
            episode=agent.episodes_done,
        )

    def q_all(self, s):
        """Q(s, a) for every action: -F(s, a)/Z (eq. 4-6) or the network's outputs (eq. 15)."""
        p = self.params
        if self.kind == FREE_ENERGY:
            z = (s @ p["W"] + p["b_hidden"])[None, :] + p["U"]
            return (s @ p["b_state"] + p["b_action"] + np.logaddexp(0.0, z).sum(axis=1)) / self.scale
        return _sigmoid(s @ p["W"]) @ p["V"]

    def grad(self, s, a):
        """grad_theta Q(s, a), a dict shaped like ``params`` (eq. 9-10 or 15)."""
        p = self.params
        if self.kind == FREE_ENERGY:
            h = _sigmoid(s @ p["W"] + p["U"][a] + p["b_hidden"]) / self.scale
            g_u = np.zeros_like(p["U"])
            g_u[a] = h
            g_ba = np.zeros_like(p["b_action"])
            g_ba[a] = 1.0 / self.scale
            return {"W": np.outer(s, h), "U": g_u, "b_state": s / self.scale, "b_action": g_ba, "b_hidden": h}
        d = _sigmoid(s @ p["W"])
        g_v = np.zeros_like(p["V"])
        g_v[:, a] = d
        return {"W": np.outer(s, d * (1.0 - d) * p["V"][:, a]), "V": g_v}

    def select(self, s, tau):
        """Eq. 13 with one uniform draw: the first action whose cumulative weight exceeds u * total."""
        q = self.q_all(s)
        if not np.all(np.isfinite(q)):
            raise FloatingPointError("the action values are not finite")
        cum = np.cumsum(np.exp((q - q.max()) / tau))
        above = np.flatnonzero(cum > self.rng.random() * cum[-1])
        return int(above[0]) if above.size else q.size - 1

    def run_episode(self, env, seed=None, max_steps=None):
        """One learning episode; returns ``{"reward", "steps", "tau"}`` (stops early after ``max_steps``)."""
        tau = self.tau0 / (1.0 + self.tauk * self.episode)  # eq. 14
        e = {name: np.zeros_like(value) for name, value in self.params.items()}
        obs, _ = env.reset(seed=seed)
        s = dense_state(env, obs)
        a = self.select(s, tau)
        total, steps = 0.0, 0
        while True:
            obs, r, terminated, truncated, _ = env.step(a)
            steps += 1
            total += float(r)
            s2 = dense_state(env, obs)
            q_sa = self.q_all(s)[a]
            g = self.grad(s, a)
            if terminated:
                a2, q_next = None, 0.0
            else:
                a2 = self.select(s2, tau)
                q_next = self.q_all(s2)[a2]
            delta = r + self.gamma * q_next - q_sa  # eq. 2 / 8
            if not math.isfinite(delta):
                raise FloatingPointError(f"the TD error is not finite in episode {self.episode}")
            for name in self.params:
                e[name] = self.gamma * self.lam * e[name] + g[name]  # eq. 3 / 9
                self.params[name] += self.alpha * delta * e[name]  # eq. 1 / 7
            if terminated or truncated or (max_steps is not None and steps >= max_steps):
                break
            s, a = s2, a2
        self.episode += 1
        return {"reward": total, "steps": steps, "tau": tau}

    def run_steps(self, env, n_steps, seed=None):
        """Learn for about ``n_steps`` environment steps (whole episodes, the last one cut short)."""
        done, records = 0, []
        while done < n_steps:
            record = self.run_episode(env, seed=seed if not records else None, max_steps=n_steps - done)
            records.append(record)
            done += record["steps"]
        return records


def dense_state(env, obs):
    """The dense float64 state vector; the robot task's is read through ``sparse_observation()``."""
    sparse = getattr(env.unwrapped, "sparse_observation", None)
    if sparse is None:
        return np.asarray(obs, dtype=np.float64)
    idx, val = sparse()
    s = np.zeros(env.observation_space.shape[0])
    s[idx] = val
    return s
