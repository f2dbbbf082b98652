"""Training the built-in policy (``handprior train``; ``docs/builtin_policy.md``).

:mod:`handprior.training.data` holds a mixture's datasets in memory and turns sampler draws into batches;
:mod:`handprior.training.trainer` runs the seeded, checkpointed, resumable loop (:class:`TrainConfig`,
:func:`load_mixture`, :func:`train`).
"""
