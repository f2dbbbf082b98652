"""The HTML report (``handprior report``): the paper's figures and tables for whatever the runs contain.

Modules:
    study      the ``--study`` file: which policies are before/after, the swap and its control, the PCA map
    runs       what the report reads from RUN_DIRs besides the metrics' arrays (manifests, stages, reps, videos)
    analyses   the metrics' cells regrouped for the figures and tables, and the paired tests
    findings   statements written from the measurements, with verdicts against the paper's claims
    figures    matplotlib figures as PNG bytes
    tables     HTML tables and number formats
    html       the self-contained page (inline CSS, base64 images and videos)
    build      assembles the sections, writes report.html and report.json
"""
