"""Environments: the task registry and the batch steppers.

* ``tasks.py``: a task name maps to a pinned environment, its episode semantics and its reference
  scores;
* ``batch.py``: :class:`~poil.envs.batch.BatchStepper`, the interface evaluation and collection
  step environments through, and :func:`~poil.envs.batch.batched`, the one factory that gives a
  stepper for a list of environments (None when they cannot be stepped as a batch);
* ``locomotion.py`` (HalfCheetah, Hopper, Walker2d v5) and ``adroit.py`` (door, hammer, pen,
  relocate): the two steppers, on ``mjdata.py``'s shared stepping of each environment's own
  ``MjData``.

Importing ``poil.envs.tasks`` imports neither MuJoCo nor the steppers.
"""
