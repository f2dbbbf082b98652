"""A built-in demonstration design as ``handprior collect`` runs: one :class:`CollectConfig` per part."""

from __future__ import annotations

from pathlib import Path

from handprior import IMAGE_SIZE
from handprior.evaluation.collect import CollectConfig
from handprior.poses.builtin_datasets import DemonstrationDesign, Size


def collect_configs(
    design: DemonstrationDesign,
    root: str | Path,
    size: Size = "full",
    cameras: str | None = None,
    workers: int = 1,
    image_size: tuple[int, int] = IMAGE_SIZE,
) -> list[CollectConfig]:
    """One collect run per part of ``design``, writing to :meth:`DemonstrationDesign.part_dirs`.

    ``cameras`` defaults to the design's own camera set; ``"none"`` collects state and action only (enough for
    first frames, and fast).
    """
    dirs = design.part_dirs(root)
    return [
        CollectConfig(
            poses=part.poses,
            locations=part.locations,
            episodes=part.episodes if size == "full" else part.derivation_episodes,
            out=dirs[part.name],
            cameras=cameras or design.cameras,
            image_size=image_size,
            workers=workers,
            seed=part.seed,
            hand=part.hand,
            pose_jitter=part.pose_jitter,
            variation=part.variation,
        )
        for part in design.parts
    ]
