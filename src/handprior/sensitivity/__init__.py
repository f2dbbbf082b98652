"""Open-loop joint sensitivity of a policy's early hand choice (``handprior sensitivity``).

A diagnostic part downstream of ``poses``, ``sim``, ``policies`` and ``metrics``: it builds start poses, renders
their first observations, queries the policy and scores the predicted actions with the HandPriorScore functions.
"""
