"""The study's collections as code: the built-in demonstration designs (their data lives in
:mod:`handprior.poses.builtin_datasets`, which derives the default poses from them) turned into ``collect`` runs
(:mod:`handprior.designs.collect`), and the stand-in dataset groups (:mod:`handprior.designs.groups`).

A part of its own because it joins poses (the designs' start poses) and evaluation (the collection runner):
``poses`` itself imports no evaluation.
"""
