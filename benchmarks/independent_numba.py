"""An independent Numba implementation of scaled FERL on the digit floor, as a yardstick for ferl's engine.

Issue 14 measures ferl's compiled engine against "an independent Numba implementation of the same algorithm"
(scaled FERL, the digit floor, the episodes of the plain NumPy implementation). This is one, written from the
paper and the lazy-trace idea only, in one function with no shared kernels: plain arrays W (N_s x K), b_state,
U, b_action, b_hidden and their traces; the input-weight traces lazy (e = c * E_hat, W_true = W + beta *
E_hat, folded when c < 1e-3 and at every episode's end), so that a step touches only the active rows;
libm's ``math.exp`` and ``math.log1p``. It drives the environment's own tables and random generator through
``ferl.envs.digit_floor`` (the dynamics, not the learning), so on the same seeds it gives the episodes of
``ferl.engine.run`` and of ``numpy_baseline.py``: the rounding differs, so parameters agree to ~1e-13, not
bit for bit.

``python benchmarks/independent_numba.py [--episodes 3000] [--rounds 5]`` times it and ferl's engine
alternately in this process (CPU time, fresh learners from seed 0, two warm-up episodes each) and checks
that both give the same episodes. Not part of the test run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numba
import numpy as np

from ferl.envs.digit_floor import START_DIGIT, draw_episode_images, floor_step
from ferl.wrappers import neutral_step_limit

FOLD_BELOW = 1e-3


@numba.njit(cache=True, boundscheck=False)
def _fold(W, EW, bs, Ebs, touched, rows, n_rows, c, beta, reset):
    K = W.shape[1]
    for n in range(n_rows):
        i = rows[n]
        for k in range(K):
            W[i, k] += beta * EW[i, k]
            EW[i, k] = 0.0 if reset else EW[i, k] * c
        bs[i] += beta * Ebs[i]
        Ebs[i] = 0.0 if reset else Ebs[i] * c
        if reset:
            touched[i] = False


@numba.njit(cache=True, boundscheck=False)
def _sample(q, tau, rng):
    m = q.max()
    total = 0.0
    for a in range(q.shape[0]):
        total += math.exp((q[a] - m) / tau)
    u = rng.random() * total
    acc = 0.0
    for a in range(q.shape[0] - 1):
        acc += math.exp((q[a] - m) / tau)
        if u < acc:
            return a
    return q.shape[0] - 1


@numba.njit(cache=True, boundscheck=False)
def _forward(W, EW, bs, Ebs, idx, nnz, xw, xe):
    """sum_i W[i], sum_i E_hat[i] over the active rows; returns (sum b_state, sum E_bs)."""
    K = W.shape[1]
    xw[:] = 0.0
    xe[:] = 0.0
    bw = 0.0
    be = 0.0
    for n in range(nnz):
        i = idx[n]
        for k in range(K):
            xw[k] += W[i, k]
            xe[k] += EW[i, k]
        bw += bs[i]
        be += Ebs[i]
    return bw, be


@numba.njit(cache=True, boundscheck=False)
def _values(U, ba, bh, Z, xw, xe, bw, be, beta, x, q):
    """Pre-activations x = b_hidden + sum W_true under beta into ``x``; Q(s, .) = -F/Z into ``q``."""
    K = x.shape[0]
    for k in range(K):
        x[k] = bh[k] + (xw[k] + beta * xe[k])
    bias = bw + beta * be
    for a in range(q.shape[0]):
        total = bias + ba[a]
        for k in range(K):
            z = x[k] + U[a, k]
            total += max(z, 0.0) + math.log1p(math.exp(-abs(z)))
        q[a] = total / Z


@numba.njit(cache=True, boundscheck=False)
def run_digit_floor(
    W, bs, U, ba, bh, Z, next_state, reward_table, terminal_table, active_idx, active_count, choice,
    env_rng, max_steps, gamma, lam, alpha, tau0, tauk, first_episode, n_episodes, draw_first, rng,
    out_steps, out_reward,
):  # fmt: skip
    N, K = W.shape
    A = U.shape[0]
    EW = np.zeros((N, K))
    Ebs = np.zeros(N)
    EU = np.zeros((A, K))
    Eba = np.zeros(A)
    Ebh = np.zeros(K)
    touched = np.zeros(N, dtype=np.bool_)
    rows = np.zeros(N, dtype=np.int64)
    xw = np.zeros(K)
    xe = np.zeros(K)
    x = np.zeros(K)  # pre-activations of s_t
    x2 = np.zeros(K)  # of s_{t+1}
    h = np.zeros(K)
    q = np.zeros(A)
    n_images = active_idx.shape[1]
    gl = gamma * lam
    for e in range(n_episodes):
        tau = tau0 / (1.0 + tauk * (first_episode + e))
        if e > 0 or draw_first:
            draw_episode_images(env_rng, n_images, choice)
        c, beta, n_rows = 1.0, 0.0, 0
        state = START_DIGIT - 1
        idx = active_idx[state, choice[state]]
        nnz = active_count[state, choice[state]]
        bw, be = _forward(W, EW, bs, Ebs, idx, nnz, xw, xe)
        _values(U, ba, bh, Z, xw, xe, bw, be, beta, x, q)
        sbias = bw + beta * be
        action = _sample(q, tau, rng)
        steps, total = 0, 0.0
        while True:
            nstate, reward, terminated = floor_step(next_state, reward_table, terminal_table, state, action)
            steps += 1
            total += reward
            # Q(s_t, a_t) and its gradient factors h / Z (eq. 10)
            q_sa = sbias + ba[action]
            for k in range(K):
                z = x[k] + U[action, k]
                q_sa += max(z, 0.0) + math.log1p(math.exp(-abs(z)))
                h[k] = 1.0 / (1.0 + math.exp(-z)) / Z
            q_sa /= Z
            # e <- gamma*lambda*e + grad (eq. 9), the input rows lazily
            c *= gl
            for a in range(A):
                for k in range(K):
                    EU[a, k] *= gl
                Eba[a] *= gl
            for k in range(K):
                Ebh[k] = Ebh[k] * gl + h[k]
                EU[action, k] += h[k]
            Eba[action] += 1.0 / Z
            inv_c = 1.0 / c
            gb = inv_c / Z
            for n in range(nnz):
                i = idx[n]
                if not touched[i]:
                    touched[i] = True
                    rows[n_rows] = i
                    n_rows += 1
                for k in range(K):
                    g = h[k] * inv_c
                    EW[i, k] += g
                    W[i, k] -= beta * g
                Ebs[i] += gb
                bs[i] -= beta * gb
            q_next = 0.0
            nidx = active_idx[nstate, choice[nstate]]
            nnnz = active_count[nstate, choice[nstate]]
            if not terminated:
                bw, be = _forward(W, EW, bs, Ebs, nidx, nnnz, xw, xe)
                _values(U, ba, bh, Z, xw, xe, bw, be, beta, x2, q)
                next_action = _sample(q, tau, rng)
                q_next = q[next_action]
            delta = reward + gamma * q_next - q_sa  # eq. 8
            if not math.isfinite(delta):
                return e
            ad = alpha * delta
            beta += ad * c  # eq. 7, the lazy input rows
            for a in range(A):
                for k in range(K):
                    U[a, k] += ad * EU[a, k]
                ba[a] += ad * Eba[a]
            for k in range(K):
                bh[k] += ad * Ebh[k]
            if terminated or steps >= max_steps:
                break
            # s_{t+1}'s pre-activations under the new parameters: same row sums, new beta and b_hidden
            for k in range(K):
                x[k] = bh[k] + (xw[k] + beta * xe[k])
            sbias = bw + beta * be
            if c < FOLD_BELOW:
                _fold(W, EW, bs, Ebs, touched, rows, n_rows, c, beta, False)
                c, beta = 1.0, 0.0
            state, action, idx, nnz = nstate, next_action, nidx, nnnz
        _fold(W, EW, bs, Ebs, touched, rows, n_rows, c, beta, True)
        EU[:] = 0.0
        Eba[:] = 0.0
        Ebh[:] = 0.0
        out_steps[e] = steps
        out_reward[e] = total
    return n_episodes


class IndependentLearner:
    """The parameters, settings and random streams of a fresh ferl learner, run by :func:`run_digit_floor`."""

    def __init__(self, config):
        from ferl.experiments.train import make_agent

        self.env, agent, env_seed = make_agent(config)
        self.env.reset(seed=env_seed)  # draws the first episode's images
        model = agent.approximator
        p = model.params
        self.arrays = [
            np.array(p[k], dtype=np.float64) for k in ("W", "b_state", "U", "b_action", "b_hidden")
        ]
        self.scale = model.scale
        self.settings = (agent.gamma, agent.lam, agent.alpha, agent.tau0, agent.tauk)
        self.rng = agent.rng
        self.episodes_done = 0
        self.max_steps = neutral_step_limit(self.env)[1] or 2**62

    def run(self, n):
        base = self.env.unwrapped
        steps, reward = np.zeros(n, np.int64), np.zeros(n)
        done = run_digit_floor(
            *self.arrays, self.scale, base.next_state, base.reward_table, base.terminal_table,
            base.active_idx, base.active_count, base.choice, base.np_random, self.max_steps,
            *self.settings, self.episodes_done, n, self.episodes_done > 0, self.rng, steps, reward,
        )  # fmt: skip
        self.episodes_done += done
        return steps[:done], reward[:done]


def _config(episodes):
    from ferl.experiments.config import resolve_config

    return resolve_config("gridworld", "scaled-ferl", episodes=episodes, seed=0)


def time_independent(episodes, warmup=2):
    learner = IndependentLearner(_config(episodes))
    learner.run(warmup)
    start = time.process_time()
    steps, _ = learner.run(episodes)
    return 1e6 * (time.process_time() - start) / steps.sum()


def time_ferl(episodes):
    from ferl.experiments.benchmark import benchmark_engine

    row = benchmark_engine("gridworld", "scaled-ferl", episodes, seed=0)
    return 1e6 * row["cpu_seconds"] / row["steps"]


def same_episodes(episodes):
    """Whether this implementation and ferl's engine give the same per-episode steps and rewards."""
    from ferl.engine import run as run_engine
    from ferl.experiments.train import make_agent

    learner = IndependentLearner(_config(episodes))
    steps, reward = learner.run(episodes)
    env, agent, env_seed = make_agent(_config(episodes))
    records = run_engine(agent, env, episodes, seed=env_seed)
    diff = float(np.max(np.abs(learner.arrays[0] - agent.approximator.params["W"])))
    return bool(np.array_equal(steps, records["steps"]) and np.array_equal(reward, records["reward"])), diff


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--check-episodes", type=int, default=3000)
    args = parser.parse_args(argv)
    same, diff = same_episodes(args.check_episodes)
    print(f"same episodes as ferl's engine over {args.check_episodes} episodes: {same} (max |dW| {diff:.1e})")
    time_independent(1)
    time_ferl(1)
    ours, theirs = [], []
    for r in range(args.rounds):
        pair = (time_independent, time_ferl) if r % 2 == 0 else (time_ferl, time_independent)
        for fn in pair:
            (ours if fn is time_independent else theirs).append(fn(args.episodes))
        print(f"round {r + 1}: independent {ours[-1]:.2f} us/step, ferl {theirs[-1]:.2f} us/step")
    ratios = [t / o for o, t in zip(ours, theirs, strict=True)]
    print(f"best: independent {min(ours):.2f}, ferl {min(theirs):.2f} us/step; "
          f"ferl / independent per round: median {statistics.median(ratios):.2f}, "
          f"range {min(ratios):.2f}-{max(ratios):.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
