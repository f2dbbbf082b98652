"""Where the Unitree G1 model comes from.

The model is MuJoCo Menagerie's ``unitree_g1/g1_with_hands.xml`` (BSD-3), resolved through the
``mujoco_menagerie`` package: on a machine with network access it downloads the model once into its cache;
with ``MENAGERIE_ROOT`` set it reads a local copy of Menagerie (``$MENAGERIE_ROOT/unitree_g1/...``) and never
touches the network. The files are never edited: every change to the model is made on an ``MjSpec``.
"""

from __future__ import annotations

import os
from pathlib import Path

from handprior.errors import HandpriorError

ROBOT = "unitree_g1"
ENTRY = "g1_with_hands"


class ModelNotFoundError(HandpriorError, RuntimeError):
    """The G1 model could not be found or downloaded."""


def robot_xml() -> Path:
    """Path of ``g1_with_hands.xml``; downloads it on first use unless ``MENAGERIE_ROOT`` is set."""
    import mujoco_menagerie

    try:
        path = Path(mujoco_menagerie.get(ROBOT).xml(ENTRY))
    except Exception as exc:  # the package raises several error types (download, registry, missing root)
        root = os.environ.get("MENAGERIE_ROOT")
        hint = (
            f"MENAGERIE_ROOT={root} does not hold {ROBOT}/{ENTRY}.xml"
            if root
            else "set MENAGERIE_ROOT to a local copy of mujoco_menagerie (e.g. ../shared/assets/menagerie)"
        )
        raise ModelNotFoundError(f"cannot load the Menagerie model {ROBOT}/{ENTRY}: {exc}; {hint}") from exc
    if not path.is_file():
        raise ModelNotFoundError(f"{path} does not exist; set MENAGERIE_ROOT to a copy of mujoco_menagerie")
    return path


def robot_spec():
    """A fresh, editable ``mujoco.MjSpec`` of the robot."""
    import mujoco

    return mujoco.MjSpec.from_file(str(robot_xml()))
