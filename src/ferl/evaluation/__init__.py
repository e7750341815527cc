"""Evaluation of a learned policy: playing it without learning, and each task's success criterion.

This layer sits above the engine and below the experiments: ``ferl.experiments.train`` calls a task's
evaluation when a run ends (its summary in ``run.json``), ``ferl evaluate`` calls it on a stored run. Each
task names its evaluation module in the task table (``ferl.tasks.Task.evaluation``); a module provides the
functions of :mod:`ferl.evaluation.generic`, which is also the evaluation of a task that names none.
"""
