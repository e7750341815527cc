"""Compiled learning loops: whole learning runs in Numba, on the environments' own compiled dynamics.

:func:`run` is the entry point: it takes a :class:`ferl.agents.SarsaLambda` and an environment made with
``gym.make`` and runs learning episodes in chunks, using the compiled loop of the environment's task when
there is one and no wrapper but the neutral ones of ``gym.make`` around it (:func:`uses_compiled_loop`),
and the agent's Python loop, through every wrapper, otherwise. Both give the same episodes.
:func:`load_kernels` loads the compiled loop ahead of a timed run.
"""

from ferl.engine.runner import load_kernels, run, uses_compiled_loop

__all__ = ["load_kernels", "run", "uses_compiled_loop"]
