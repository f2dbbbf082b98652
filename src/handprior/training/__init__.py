"""Training the built-in policy (``handprior train``; ``docs/builtin_policy.md``).

:mod:`handprior.training.data` holds a mixture's datasets in memory and turns sampler draws into batches;
:mod:`handprior.training.step` computes a step's gradient on single-threaded workers (one batch shard each);
:mod:`handprior.training.train_config` holds a run's settings (:class:`TrainConfig`, torch-free, nesting the policy's
:class:`~handprior.policies.builtin_config.BuiltinConfig`); :mod:`handprior.training.trainer` runs the seeded,
checkpointed, resumable loop (:func:`load_mixture`, :func:`train`); :mod:`handprior.training.configs` names the
paper's Table II mixtures.
"""
