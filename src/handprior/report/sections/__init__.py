"""The report's sections in page order: each a function of the :class:`~handprior.report.context.Context` returning
an :class:`~handprior.report.html.Section` (its HTML and its numbers for report.json).

A new section is a module (here, or beside the others in ``report/``) and one line in :data:`SECTIONS`. The
summaries at the top (:data:`SUMMARIES`) read the other sections' results, so they are built last.
"""

from __future__ import annotations

from handprior.report import drilldown
from handprior.report.augmentation_view import fig5a_section, fig5b_section
from handprior.report.composition import composition_section
from handprior.report.hand_modes import hand_modes_section
from handprior.report.paper_figures import fig1_section
from handprior.report.paper_interventions import fig7_section, table3_section
from handprior.report.paper_tables import table1_section, table2_section
from handprior.report.sections import (
    augmentation,
    behaviour,
    controls,
    diagnosis,
    diversification,
    glance,
    hand_prior,
    interventions,
    manifests,
    overview,
    pca,
    pose_groups,
    seeds,
    stages,
    success,
    transfer,
    wrist_masks,
)
from handprior.report.sensitivity import build_section as pose_sensitivity
from handprior.report.verdict_sections import findings_section, reading_section
from handprior.report.window_curve import window_curve_section

SUMMARIES = (diagnosis.section, glance.section)
"""Built after the others, in this order (they read ``Context.built``; the glance heads with the diagnosis), shown
first."""
SECTIONS = (
    glance.section,
    diagnosis.section,
    overview.section,
    findings_section,
    reading_section,
    seeds.section,
    table1_section,
    table2_section,
    fig1_section,
    success.section,
    hand_prior.section,
    window_curve_section,
    pose_groups.section,
    behaviour.section,
    hand_modes_section,
    interventions.section,
    table3_section,
    fig7_section,
    controls.section,
    transfer.section,
    wrist_masks.section,
    pca.section,
    diversification.section,
    fig5a_section,
    fig5b_section,
    augmentation.section,
    composition_section,
    stages.section,
    drilldown.section,
    manifests.section,
    pose_sensitivity,
)
"""In page order (the findings use the analyses the later sections show; the Context computes each once)."""
