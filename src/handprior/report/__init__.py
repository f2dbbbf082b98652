"""The HTML report (``handprior report``): the paper's figures and tables for whatever the runs contain.

Modules:
    study      the ``--study`` file: which policies are before/after, the swap and its control, the PCA map
    runs       what the report reads from RUN_DIRs besides the metrics' arrays (manifests, stages, reps, videos)
    analyses   the metrics' cells regrouped for the figures and tables, and the paired tests
    findings   statements written from the measurements, with verdicts against the paper's claims
    figures    matplotlib figures as PNG bytes
    tables     HTML tables and number formats
    html       the self-contained page (inline CSS and script, base64 images and videos)
    context    the bottom: the Context every section reads, the JSON forms of the analyses' records
    sections   one module per section and the registration list SECTIONS (page order)
    finding_index  a finding's question, unit, policies, anchor and needed n (the summaries at the top)
    compare    two studies side by side (``handprior report A B --compare``)
    build      runs the sections, writes report.html and report.json
"""
