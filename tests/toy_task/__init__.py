"""A task made by ARCHITECTURE.md's recipe alone (``test_toy_task.py``): ``chain.py`` is its environment,
``loop.py`` its compiled loop, ``evaluation.py`` its evaluation, and ``TASK`` its entry in the task table."""

from ferl.tasks import Task

TASK = Task(
    "toy-chain",
    "ferl-tests/Chain-v0",
    "toy_task.chain:ChainEnv",
    max_steps=50,
    gamma=0.9,
    default_episodes=200,
    observation_size="toy_task.chain:observation_size",
    loop="toy_task.loop",
    evaluation="toy_task.evaluation",
    tauk=0.05,
    title="chain",
    summary="A chain of states, the goal at its right end (ferl's tests)",
    reward_reaches_one=True,
)
