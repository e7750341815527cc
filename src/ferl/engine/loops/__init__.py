"""The compiled-loop module of each task, named by ``ferl.tasks.Task.loop`` and imported by
``ferl.engine.runner`` when the task first runs. Each defines its compiled environment and the four
operations of :mod:`ferl.engine.loop` for it, its compiled entry and ``run_chunk``."""
