"""The numbers Elfwing, Uchibe & Doya (2013) report, each with the sentence and section it comes from.

Schedules are ``(tau0, tauk)`` pairs of eq. 14; goal settings of the robot task are ``n_goals`` (1..4).
A value the paper does not state is absent (or ``None``), never guessed. The helpers at the end say how a
ferl number is judged against a paper number; the report computes every verdict with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ferl import methods as methods_


@dataclass(frozen=True)
class PaperValue:
    """A value reported by the paper, with its section and the sentence it is read from."""

    value: object
    section: str
    quote: str


#: The paper's three methods, in its order (ferl.methods.PAPER_METHODS); the paper's values below are about
#: these only. METHOD_LABELS names every method of ferl.methods, the paper's and those after it.
METHODS = methods_.PAPER_METHODS
METHOD_LABELS = {name: m.label for name, m in methods_.METHODS.items()}

TAU0S = PaperValue(
    (0.5, 1.0, 2.0), "3", "we tested ... action selection with tau0 set to 0.5, 1, and 2 and tauk set to ..."
)
TAUKS = PaperValue((0.01, 0.001, 0.0005), "3", "... and tauk set to 0.01, 0.001, and 0.0005 (Equation 14).")
SCHEDULES = tuple((t0, tk) for t0 in TAU0S.value for tk in TAUKS.value)

GRID_RUNS = PaperValue(
    20, "3.1", "we performed 20 simulation runs for each method and each setting of tau0 and tauk."
)
ROBOT_RUNS = PaperValue(
    10, "3.2", "computed over every 100 episodes and 10 simulation runs for each experiment."
)
GRID_MAX_STEPS = PaperValue(
    1000, "2.4", "An episode ended ... after a maximum number of steps (set to 1000)."
)
ROBOT_MAX_STEPS = PaperValue(
    2000, "2.5", "... or when the length of the episode exceeded a fixed threshold of 2000 time steps."
)
OPTIMAL_STEPS = PaperValue(
    8, "3.1", "converged close to the optimal number of steps of 8 after about 5000 episodes"
)

# --- Figure 4 and the success rates (section 3.1) --------------------------------------------------------
SCALED_FERL_SUCCESS = PaperValue(
    {s: (0.9 if s == (2.0, 0.0005) else 1.0) for s in SCHEDULES},
    "3.1",
    "scaled FERL was successful in 100% (20) of the simulation runs for eight settings of tau0 and tauk. "
    "The only exception was, again, the experiment with tau0 = 2 and tauk = 0.0005, where 90% (18) of the "
    "simulation runs were successful.",
)
FERL_BEST_SUCCESS = PaperValue(
    (0.7, (1.0, 0.001)), "3.1", "For FERL, the highest success rate was 70% (tau0 = 1 and tauk = 0.001)"
)
FERL_MEAN_SUCCESS = PaperValue(0.3, "3.1", "... and the average success rate was only 30%.")
NNRL_BEST_SUCCESS = PaperValue(
    (1.0, (1.0, 0.001)),
    "3.1",
    "For NNRL, the highest rate of successful learning was 100% of the simulations runs (tau0 = 1 and "
    "tauk = 0.001)",
)
NNRL_MEAN_SUCCESS = PaperValue(
    0.76, "3.1", "the average success rate, computed over all nine settings of tau0 and tauk, was 76%."
)
BEST_SUCCESS = {"ferl": FERL_BEST_SUCCESS, "nnrl": NNRL_BEST_SUCCESS}
MEAN_SUCCESS = {"ferl": FERL_MEAN_SUCCESS, "nnrl": NNRL_MEAN_SUCCESS}

#: Schedules whose average reward converged close to the maximum of 1 (Figure 4).
CONVERGED_SCHEDULES = {
    "scaled-ferl": PaperValue(
        tuple(s for s in SCHEDULES if s != (2.0, 0.0005)),
        "3.1",
        "The learning converged to average reward values exactly equal to, or close to equal to, the "
        "maximum reward of 1 for 8 out of the 9 different settings ... The only exception was the "
        "experiment with the largest initial temperature (tau0 = 2) and lowest discount rate (tauk = 0.0005)",
    ),
    "ferl": PaperValue(
        ((1.0, 0.001), (2.0, 0.01)),
        "3.1",
        "FERL achieved this for only two settings of tau0 and tauk (dashed green and solid blue lines in "
        "Figure 4)",
    ),
    "nnrl": PaperValue(
        ((1.0, 0.001), (1.0, 0.0005), (2.0, 0.001)),
        "3.1",
        "NNRL achieved this for three settings (dashed green, dotted green, and dashed blue lines in Figure "
        "4).",
    ),
}
CLOSE_TO_ONE_EPISODE = PaperValue(
    2500,
    "3.1",
    "In the experiment with the smallest initial temperature (tau0 = 0.5) and highest discount rate "
    "(tauk = 0.01), the average learning performance reached close to 1 after about 2500 episodes",
)
EXACTLY_ONE_EPISODE = PaperValue(
    5250,
    "3.1",
    "The learning then converged after about 5250 episodes with the average reward exactly equal to 1 with 0 "
    "variance.",
)

# --- Figure 5 (section 3.1) ------------------------------------------------------------------------------
FIG5_SCHEDULES = PaperValue(
    ((0.5, 0.01), (1.0, 0.001), (2.0, 0.0005)),
    "3.1",
    "Figure 5 shows the average learned Q-values ... in the experiments with tau0 = 0.01 and tauk = 0.01 "
    "(left panel), tau0 = 1 and tauk = 0.001 (middle panel), and tau0 = 2 and tauk = 0.0005 (right panel) "
    "[tau0 = 0.01 is not one of the tested values: read as 0.5, the other initial temperature of Figure 4's "
    "fastest schedule]",
)
PATH = PaperValue(
    (1, 2, 3, 6, 9, 8, 7, 4),
    "2.4",
    "The agent started each episode at state 1 and the goal of the task was to reach state 5 by moving "
    "counterclockwise along a path through states 2, 3, 6, 9, 8, 7, and 4.",
)
FINAL_STEPS = PaperValue(
    {(0.5, 0.01): 8.0, (1.0, 0.001): 10.2, (2.0, 0.0005): 19.8},
    "3.1",
    "The average number of steps to goal converged ... to exactly 8 steps after about 25,000 episodes. ... "
    "The average number of steps to the goal were 10.2 steps (tau0 = 1 and tauk = 0.001) and 19.8 steps "
    "(tau0 = 2 and tauk = 0.0005).",
)
OPTIMAL_Q = PaperValue(
    {"optimal": -1, "wall": 0, "away": 1},
    "3.1",
    "the optimal Q-values (dashed red lines) were equal to gamma^(t-1), where t is the number of steps to "
    "the goal. A move into a wall increased the steps to the goal by one (optimal Q-values equal to gamma^t "
    "...) and actions that moved agent away from the goal increased the steps to the goal by 2 (... "
    "gamma^(t+1))",
)
#: States (of the 8 on the path) whose mean learned Q-values are in the optimal order; "< 8" is "several
#: in the wrong order" (the paper gives no count).
Q_ORDER = PaperValue(
    {(0.5, 0.01): 7, (1.0, 0.001): 8, (2.0, 0.0005): 8},
    "3.1",
    "For the non-optimal actions, the average Q-values differed significantly from the optimal Q-values and "
    "for several states the learned values were in the wrong order. ... [larger tau0, lower tauk:] In both "
    "experiments, there were clear separations between the average Q-values for all actions in all states.",
)
Q_OPTIMAL_FAST = PaperValue(
    "almost perfect",
    "3.1",
    "In the experiment with the smallest initial temperature and highest discount rate (left panel in Figure "
    "5), scaled FERL learned almost perfect Q-values for the optimal actions.",
)
PREMATURE_REWARD = PaperValue(
    -0.01, "2.4", "negative reward (-0.01) for premature state transitions to the absorbing goal state"
)

# --- Figure 6 (section 3.1) ------------------------------------------------------------------------------
FIG6_GROUPS = PaperValue(
    (("South", (1, 2, 4)), ("East", (3, 6)), ("North", (8, 9)), ("West", (7,))),
    "3.1",
    "grouped according to state and optimal action, i.e., South for states 1, 2, and 4, East for states 3 "
    "and 6, North for states 8 and 9, and West for state 7.",
)
FERL_SILENT = PaperValue(
    "majority",
    "3.1",
    "The action-coding was achieved with a few active hidden nodes and the majority of the nodes were silent "
    "for all state inputs.",
)
SCALED_FERL_SILENT = PaperValue(
    0,
    "3.1",
    "In contrast, the coding learned by scaled FERL was much more complex with no silent hidden nodes.",
)
SEPARATION = PaperValue(
    "scaled FERL > FERL",
    "3.1",
    "FERL learned a very sparse and strong action-coding with minimal separation between images of the same "
    "digit and between states with the same optimal action. ... [scaled FERL:] there was also clear "
    "differentiation between states and even individual state images.",
)
FERL_CODING_NODE = PaperValue(
    {"South": (0.16, 0.04), "East": (0.44, 0.06), "North": (0.92, 0.03), "West": (0.65, 0.06)},
    "3.1",
    "the action-coding was achieved using almost only hidden node 17. The actions were separated by "
    "differences in the node's activation level: 0.16 +- 0.04 for South, 0.44 +- 0.06 for East, 0.92 +- 0.03 "
    "for North, and 0.65 +- 0.06 for West.",
)

# --- Figure 7 (section 3.2) ------------------------------------------------------------------------------
ROBOT_SCHEDULES = PaperValue(
    {"scaled-ferl": (0.5, 0.01), "ferl": (0.5, 0.002), "nnrl": (0.5, 0.002)},
    "3",
    "tau0 was set to 0.5 for all three methods. tauk was set to 0.01 for scaled FERL and 0.002 for FERL and "
    "NNRL.",
)
ROBOT_P_VALUE = PaperValue(
    0.001,
    "3.2",
    "The learning converged faster and the final learning performance was significantly better (p < 0.001) "
    "in all four experiments. The only exception was NNRL in the one goal experiment, which performed very "
    "similar to scaled FERL",
)
#: (method, n_goals) pairs the paper exempts from "significantly better (p < 0.001)".
ROBOT_NOT_SIGNIFICANT = (("nnrl", 1),)
ROBOT_FAILED_RUNS = PaperValue(
    {
        ("scaled-ferl", 1): 0,
        ("scaled-ferl", 2): 0,
        ("scaled-ferl", 3): 0,
        ("scaled-ferl", 4): 0,
        ("nnrl", 4): 7,
        ("ferl", 1): 0,
        ("ferl", 2): 1,
        ("ferl", 3): 4,
        ("ferl", 4): 5,
    },
    "3.2",
    "Scaled FERL converged to similar average number of time steps to goal, with low variance, in all "
    "simulation runs ... NNRL failed to learn to navigate to the goal for at least one starting area and "
    "one goal area in 7 (out of 10) simulation runs [4 goals]. ... [FERL:] The learning only failed in one "
    "simulation run, in the experiment with two goals. ... In the experiments with 3 and 4 goals, the "
    "learning performance decreased significantly and the learning failed in 4 and 5 simulation runs, "
    "respectively.",
)


# --- Figures 8 and 9 (section 3.2) ---------------------------------------------------------------------
FIG8_GOALS = PaperValue(
    2,
    "3.2",
    "Figure 8 shows typical trajectories learned by FERL (left panel) and scaled FERL (right panel) for "
    "navigating to the northeast (NE) goal and the southwest (SW) goal in the experiment with two goals, "
    "starting from the center of the south starting area and the north starting area, respectively, and "
    "facing the outer wall.",
)
FERL_NE_ACTIONS = PaperValue(
    ("curve right", "rotate left"),
    "3.2",
    "FERL learned a policy which selected separate combinations of actions for navigation to different goal "
    "areas. In the example shown in the left panel in Figure 8, the robot only executed the curve right and "
    "the rotate left actions to reach the NE goal, after the initial part of the trajectory.",
)
SCALED_FERL_SIMILAR_ACTIONS = PaperValue(
    "similar actions in corresponding positions",
    "3.2",
    "Scaled FERL learned a policy which selected similar actions in corresponding positions along the "
    "trajectories to different goals, as shown in the right panel in Figure 8.",
)
FERL_ROBOT_CODING_NODES = PaperValue(
    {"rotate left": 6, "curve left": 7},
    "3.2",
    "Each action corresponded to the activation of one or few hidden nodes, e.g., hidden node 6 coded "
    "action 5 (rotate left) and hidden node 7 coded action 4 (curve left).",
)
SCALED_FERL_ROBOT_DIFFERENTIATION = PaperValue(
    "clear differentiation between states",
    "3.2",
    "In contrast to FERL, there was clear differentiation in the hidden activation patterns for different "
    "states (right panels in Figure 9).",
)
NO_SILENT_NODES = PaperValue(
    0,
    "4",
    "FERL learned a very sparse action-coding with little separation between different states "
    "corresponding to the same action. In contrast, scaled FERL learned a much richer neural encoding with "
    "no silent hidden nodes and clear separation between different states corresponding to the same action.",
)


# --- Judging a ferl value against a paper value ------------------------------------------------------------
MATCHES = "matches"


def verdict(paper, ours, tolerance):
    """``matches`` when ``|ours - paper| <= tolerance``, else higher/lower than the paper; NaN: no data."""
    if ours is None or paper is None or not math.isfinite(ours):
        return "no ferl data"
    if abs(ours - paper) <= tolerance + 1e-12:
        return MATCHES
    return "higher than the paper" if ours > paper else "lower than the paper"


def rate_tolerance(paper_rate, n_runs):
    """Two binomial standard errors of a rate over ``n_runs`` runs, and never less than one run (1/n)."""
    n = max(int(n_runs), 1)
    return max(2.0 * math.sqrt(paper_rate * (1.0 - paper_rate) / n), 1.0 / n)


def steps_tolerance(paper_steps, standard_error):
    """10% of the paper's value or two standard errors of ferl's mean over runs, whichever is larger."""
    se = standard_error if math.isfinite(standard_error) else 0.0
    return max(0.1 * abs(paper_steps), 2.0 * se)
