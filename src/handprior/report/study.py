"""The study file (``handprior report --study study.json``): which policies and runs play which part.

::

    {"title": str, "quick": bool, "pca_png": path, "pca_json": path, "poses_png": path, "augment_png": path,
     "swap_files": [path, ...],
     "main_episodes": [lo, hi],
     "diversification": {"before": [recipe, ...], "after": [recipe, ...], "poses": [pose, ...]},
     "wrist": {"before": [recipe, ...], "after": [recipe, ...], "poses": [pose, ...]},
     "seeds": {recipe: [checkpoint, ...], ...},
     "augmentation": {"pose": pose, "before": recipe, "after": recipe, "sham": recipe,
                      "selection_policies": [checkpoint, ...],
                      "selection_episodes": [lo, hi], "confirmation_episodes": [lo, hi]},
     "swap": {"policy": policy, "base": pose, "source": pose, "intervention": condition, "control": condition,
              "reverse": condition, "reverse_control": condition,
              "selection_episodes": [lo, hi], "confirmation_episodes": [lo, hi]},
     "wrist_masks": {"selection_episodes": [lo, hi], "confirmation_episodes": [lo, hi]},
     "sensitivity": {"open_loop": path, "risk": path, "sweep": path},
     "composition": {"configurations": {"A1": recipe, "B2": recipe, ...}},
     "controls": {"scripted": {policy: str, ...}, "learned_prior": {policy: share, ...},
                  "swap": {"base": pose, "source": pose, "intervention": condition, "control": condition,
                           "reverse": condition, "reverse_control": condition,
                           "selection_episodes": [lo, hi], "confirmation_episodes": [lo, hi]}},
     "notes": [str, ...]}

``augment_png``: the augmentation poses rendered by ``handprior poses render`` (Fig. 5b); ``swap_files``: the
pose files ``handprior poses swap`` wrote for the paper's interventions, whose provenance says which joints were
requested and whether they had to be extended (Table III shows a requested swap that was not run, with why).

Every key is optional, and so are ``diversification.poses`` and every ``swap`` key but ``intervention``.
``before[i]`` is compared with ``after[i]`` (``wrist``: ``before`` without, ``after`` with wrist cameras).

Replicated training: ``seeds`` maps a recipe name to the policies (of the runs) of its independently trained
checkpoints (the demo names them ``<recipe>@seed<s>``). Wherever the study names a policy for a *recipe*
comparison — ``diversification``/``wrist`` ``before``/``after``, ``augmentation`` ``before``/``after``/``sham``,
``composition.configurations`` values — the name may be a key of ``seeds``; a name that is no key is a recipe of
one checkpoint (itself). The recipe findings then use the checkpoint as their unit
(:mod:`handprior.report.recipes`). ``swap.policy`` names one checkpoint (never a recipe). A checkpoint belongs to
one recipe at most. ``augmentation.sham``: the recipe retrained with as many added episodes at poses far from the
weak one (the finding becomes augmented − sham); ``augmentation.selection_policies``: the checkpoints the weak pose
was chosen on — left out of the verdict's checkpoints, which the report says (a recipe with no checkpoint left,
or an ``after``/``sham`` checkpoint among them, is an error).

``controls``: the policies whose hand prior is known (:mod:`handprior.demo.controls`): ``scripted`` maps each
scripted control to what its rule must show, ``learned_prior`` each built-in policy trained with planted
right-hand demonstrations to their share in [0, 1]; ``swap`` is the swap they all ran (the keys of ``swap`` above
but ``policy``; ``intervention`` and ``base`` required). Controls are never in the A-group's families nor the σ pool; the report's
"Controls" section judges each one's swap findings in a family of its own. A policy may not be both kinds.

Episode ranges are half-open ``[lo, hi)`` of episode indices. A pose chosen from the data (the weakest, the most
biased) is chosen on its ``selection_episodes`` and tested on its ``confirmation_episodes`` only: the verdicts of
augmentation, the swaps and the wrist masks use only confirmation episodes, and the selection episodes are shown
apart, labelled. ``main_episodes``: the indices of the all-pose evaluation; the pose-level findings (pose
dependence, residual bias, teleop_default, target responsiveness, diversification, wrist cameras) use only these,
so the extra episodes probes add at the chosen poses do not enter them. Without a range, every episode counts.

Relative paths are relative to the study file's folder. Loading checks types only;
:func:`handprior.report.build.build_report` checks the names against the runs. Errors name the file and the field.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from handprior.errors import HandpriorError
from handprior.vocabulary import TABLE2_CONFIGURATIONS

DEFAULT_TITLE = "handprior report"


class StudyError(HandpriorError, ValueError):
    """A study file that cannot be read or violates the format; the message names the file and the field."""


@dataclass(frozen=True)
class Diversification:
    """``before[i]`` (trained on few poses) against ``after[i]`` (trained on diversified poses), over ``poses``
    (``None``: every pose all of them were evaluated on)."""

    before: tuple[str, ...]
    after: tuple[str, ...]
    poses: tuple[str, ...] | None = None


EpisodeRange = tuple[int, int]
"""Half-open ``[lo, hi)`` range of episode indices."""


def in_range(index, episodes: EpisodeRange | None):
    """Boolean mask of the episode indices inside ``episodes`` (everything when ``None``)."""
    index = np.asarray(index)
    if episodes is None:
        return np.ones(index.shape, dtype=bool)
    return (index >= episodes[0]) & (index < episodes[1])


@dataclass(frozen=True)
class Augmentation:
    """Success at ``pose`` of policy ``before`` and of ``after`` (trained with augmentation poses around it);
    the pose was chosen on ``selection_episodes`` and is tested on ``confirmation_episodes``."""

    pose: str
    before: str
    after: str
    selection_episodes: EpisodeRange | None = None
    confirmation_episodes: EpisodeRange | None = None
    sham: str | None = None
    """The recipe retrained with as many added episodes far from ``pose``: the finding is ``after`` − ``sham``."""
    selection_policies: tuple[str, ...] = ()
    """The checkpoints ``pose`` was chosen on (left out of the verdict's checkpoints)."""


@dataclass(frozen=True)
class Swap:
    """The joint-swap the study singled out: ``intervention`` against its ``control`` and the baseline.

    ``policy``: ``None`` means every policy that ran the intervention; ``base`` and ``source`` label the table
    (the base must be the pose the intervention is recorded under).
    """

    intervention: str
    control: str | None = None
    policy: str | None = None
    base: str | None = None
    source: str | None = None
    reverse: str | None = None
    reverse_control: str | None = None
    selection_episodes: EpisodeRange | None = None
    confirmation_episodes: EpisodeRange | None = None


@dataclass(frozen=True)
class WristMasks:
    """The episode ranges of the wrist-mask probe (at a pose chosen from the data)."""

    selection_episodes: EpisodeRange | None = None
    confirmation_episodes: EpisodeRange | None = None


@dataclass(frozen=True)
class Study:
    """The whole study file; ``path`` is where it was read from (``None``: no study given)."""

    path: Path | None = None
    title: str = DEFAULT_TITLE
    quick: bool = False
    pca_png: Path | None = None
    pca_json: Path | None = None
    main_episodes: EpisodeRange | None = None
    poses_png: Path | None = None
    augment_png: Path | None = None
    swap_files: tuple[Path, ...] = ()
    diversification: Diversification | None = None
    wrist: Diversification | None = None
    augmentation: Augmentation | None = None
    swap: Swap | None = None
    wrist_masks: WristMasks | None = None
    sensitivity: SensitivityFiles | None = None
    composition: Composition | None = None
    controls: Controls | None = None
    notes: tuple[str, ...] = ()
    seeds: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Recipe → the policies of its independently trained checkpoints (``{}``: every policy is its own recipe)."""

    def checkpoints(self, name: str) -> tuple[str, ...]:
        """The checkpoints of recipe ``name`` (itself when ``seeds`` does not name it)."""
        return self.seeds.get(name, (name,))

    def recipe_of(self, checkpoint: str) -> str:
        """The recipe a checkpoint was trained by (itself when no ``seeds`` entry lists it)."""
        return next((recipe for recipe, members in self.seeds.items() if checkpoint in members), checkpoint)

    def verdict_checkpoints(self, name: str) -> tuple[str, ...]:
        """The checkpoints of ``name`` a recipe verdict uses: without the augmentation's selection checkpoints."""
        chosen = set(self.augmentation.selection_policies) if self.augmentation else set()
        return tuple(c for c in self.checkpoints(name) if c not in chosen)

    @property
    def control_policies(self) -> frozenset[str]:
        """Every policy the ``controls`` key names (empty without it)."""
        return self.controls.policies if self.controls else frozenset()


@dataclass(frozen=True)
class SensitivityFiles:
    """What the "Pose sensitivity" section reads: ``handprior sensitivity``'s result (with its validation swaps),
    ``handprior poses risk``'s result and ``handprior sweep``'s ``sweep.json`` (PNGs beside each)."""

    open_loop: Path | None = None
    risk: Path | None = None
    sweep: Path | None = None


@dataclass(frozen=True)
class Composition:
    """Which policy of the runs was trained as which Table II configuration (``vocabulary.TABLE2_CONFIGURATIONS``):
    the composition section and its findings (:mod:`handprior.report.composition_findings`)."""

    configurations: dict[str, str]

    def policy(self, configuration: str) -> str | None:
        return self.configurations.get(configuration)


@dataclass(frozen=True)
class Controls:
    """Policies with a known hand prior (``scripted``: policy → what it must show; ``learned_prior``: policy →
    share of planted right-hand demonstrations) and the ``swap`` they ran (``Swap.policy`` unset)."""

    scripted: dict[str, str]
    learned_prior: dict[str, float]
    swap: Swap

    @property
    def policies(self) -> frozenset[str]:
        return frozenset(self.scripted) | frozenset(self.learned_prior)


_KEYS = ("title", "quick", "pca_png", "pca_json", "poses_png", "augment_png", "swap_files", "main_episodes",
         "diversification", "wrist", "augmentation", "swap", "wrist_masks", "sensitivity", "composition", "controls",
         "notes", "seeds")


def load_study(path: str | Path) -> Study:
    """Read and type-check a study file (``StudyError`` names the file and the field)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file") from None
    except (OSError, ValueError) as exc:
        raise StudyError(f"{path}: not valid JSON ({exc})") from None
    fields = _Fields(doc, f"{path}", _KEYS)
    study = Study(
        path=path,
        title=fields.text("title") or DEFAULT_TITLE,
        quick=fields.flag("quick"),
        pca_png=fields.path("pca_png", path.parent),
        pca_json=fields.path("pca_json", path.parent),
        main_episodes=fields.episodes("main_episodes"),
        poses_png=fields.path("poses_png", path.parent),
        augment_png=fields.path("augment_png", path.parent),
        swap_files=tuple(path.parent / Path(p).expanduser() for p in fields.texts("swap_files") or ()),
        diversification=fields.nested("diversification", _diversification),
        wrist=fields.nested("wrist", _diversification),
        augmentation=fields.nested("augmentation", _augmentation),
        swap=fields.nested("swap", _swap),
        sensitivity=fields.nested("sensitivity", lambda f: SensitivityFiles(
            *(f.path(key, path.parent) for key in _NESTED_KEYS["sensitivity"]))),
        wrist_masks=fields.nested("wrist_masks", _wrist_masks),
        composition=fields.nested("composition", _composition),
        controls=fields.nested("controls", _controls),
        notes=fields.texts("notes") or (),
        seeds=_seeds(fields),
    )
    check_recipes(study, f"{path}")
    return study


def _seeds(fields: _Fields) -> dict[str, tuple[str, ...]]:
    mapping = fields._get("seeds", dict, "an object mapping recipe names to lists of checkpoint policies", False)
    if mapping is None:
        return {}
    seeds, owner = {}, {}
    for recipe, members in mapping.items():
        where = f"{fields.where}: seeds.{recipe}"
        if not recipe.strip() or not isinstance(members, list) or not members or not all(
                isinstance(m, str) and m.strip() for m in members):
            raise StudyError(f"{where}: must be a non-empty list of non-empty checkpoint policy names")
        if len(set(members)) != len(members):
            raise StudyError(f"{where}: lists a checkpoint twice")
        for member in members:
            if member in owner:
                raise StudyError(f"{where}: checkpoint {member!r} is also listed under seeds.{owner[member]} (a "
                                 "checkpoint is trained by one recipe)")
            owner[member] = recipe
        seeds[recipe] = tuple(members)
    both = sorted(set(seeds) & set(owner))
    if both:
        raise StudyError(f"{fields.where}: seeds: {', '.join(both)} is both a recipe and a checkpoint")
    return seeds


def check_recipes(study: Study, where: str) -> None:
    """The checkpoint-unit keys name checkpoints, and the augmentation's selection checkpoints leave each compared
    recipe at least one checkpoint (``after``/``sham``, trained after the choice, must not be among them)."""
    if study.swap is not None and study.swap.policy in study.seeds:
        raise StudyError(f"{where}: swap.policy {study.swap.policy!r} is a recipe (a key of seeds); a swap tests one "
                         f"checkpoint: name one of {', '.join(study.seeds[study.swap.policy])}")
    a = study.augmentation
    if a is None or not a.selection_policies:
        return
    chosen = set(a.selection_policies)
    for key, name in (("after", a.after), ("sham", a.sham)):
        overlap = sorted(chosen & set(study.checkpoints(name))) if name else []
        if overlap:
            raise StudyError(f"{where}: augmentation.selection_policies names {', '.join(overlap)}, a checkpoint of "
                             f"augmentation.{key} ({name!r}): the weak pose must be chosen on other checkpoints")
    if not study.verdict_checkpoints(a.before):
        raise StudyError(f"{where}: augmentation.selection_policies holds every checkpoint of augmentation.before "
                         f"({a.before!r}): the verdict needs independently trained ones (add seeds)")


def _diversification(fields: _Fields) -> Diversification:
    before, after = fields.texts("before", required=True), fields.texts("after", required=True)
    if len(before) != len(after):
        raise StudyError(f"{fields.where}: 'before' and 'after' must list as many policies (paired by position)")
    return Diversification(before=before, after=after, poses=fields.texts("poses"))


def _augmentation(fields: _Fields) -> Augmentation:
    return Augmentation(*(fields.text(key, required=True) for key in ("pose", "before", "after")),
                        **_ranges(fields), sham=fields.text("sham"),
                        selection_policies=fields.texts("selection_policies") or ())


def _swap(fields: _Fields) -> Swap:
    return Swap(
        intervention=fields.text("intervention", required=True),
        **{key: fields.text(key) for key in ("control", "policy", "base", "source", "reverse", "reverse_control")},
        **_ranges(fields),
    )


def _wrist_masks(fields: _Fields) -> WristMasks:
    return WristMasks(**_ranges(fields))


def _composition(fields: _Fields) -> Composition:
    mapping = fields._get("configurations", dict, "an object mapping configuration IDs to policy names", True)
    unknown = sorted(set(mapping) - set(TABLE2_CONFIGURATIONS))
    if unknown:
        raise StudyError(f"{fields.where}: configurations: unknown ID(s) {', '.join(unknown)}; the IDs are "
                         f"{', '.join(TABLE2_CONFIGURATIONS)}")
    if not all(isinstance(v, str) and v.strip() for v in mapping.values()):
        raise StudyError(f"{fields.where}: configurations: every value must be a non-empty policy name")
    return Composition({c: mapping[c] for c in TABLE2_CONFIGURATIONS if c in mapping})


def _controls(fields: _Fields) -> Controls:
    scripted = fields._get("scripted", dict, "an object mapping policy names to what each must show", False) or {}
    if not all(isinstance(v, str) for v in scripted.values()):
        raise StudyError(f"{fields.where}: scripted: every value must be a string (what the control must show)")
    learned = fields._get("learned_prior", dict, "an object mapping policy names to shares in [0, 1]", False) or {}
    bad = sorted(k for k, v in learned.items() if isinstance(v, bool) or not isinstance(v, (int, float))
                 or not 0 <= v <= 1)
    if bad:
        raise StudyError(f"{fields.where}: learned_prior: {', '.join(bad)}: a share must be a number in [0, 1]")
    both = sorted(set(scripted) & set(learned))
    if both:
        raise StudyError(f"{fields.where}: {', '.join(both)} listed as both scripted and learned_prior")
    swap = fields._get("swap", dict, "an object (the swap the controls ran)", True)
    swap_fields = _Fields(swap, f"{fields.where}: swap", _CONTROLS_SWAP_KEYS)
    swap_fields.text("base", required=True)  # the base rate of every control is read there
    return Controls(dict(scripted), {k: float(v) for k, v in learned.items()}, _swap(swap_fields))


RANGE_KEYS = ("selection_episodes", "confirmation_episodes")


def _ranges(fields: _Fields) -> dict:
    ranges = {key: fields.episodes(key) for key in RANGE_KEYS}
    selection, confirmation = ranges["selection_episodes"], ranges["confirmation_episodes"]
    if selection and confirmation and selection[0] < confirmation[1] and confirmation[0] < selection[1]:
        raise StudyError(f"{fields.where}: selection_episodes {list(selection)} and confirmation_episodes "
                         f"{list(confirmation)} overlap: a pose chosen on some episodes must be tested on others")
    return ranges


class _Fields:
    """Typed access to the keys of one JSON object; every error names ``where`` and the key."""

    def __init__(self, doc: Any, where: str, keys: tuple[str, ...]):
        if not isinstance(doc, dict):
            raise StudyError(f"{where}: must be a JSON object")
        unknown = sorted(set(doc) - set(keys))
        if unknown:
            raise StudyError(f"{where}: unknown key(s) {', '.join(unknown)}; the keys are {', '.join(keys)}")
        self.doc, self.where = doc, where

    def _get(self, key: str, kind: type, description: str, required: bool) -> Any:
        value = self.doc.get(key)
        if value is None:
            if required:
                raise StudyError(f"{self.where}: '{key}' is required")
            return None
        if not isinstance(value, kind):
            raise StudyError(f"{self.where}: '{key}' must be {description}")
        return value

    def text(self, key: str, required: bool = False) -> str | None:
        value = self._get(key, str, "a string", required)
        if value is not None and not value.strip():
            raise StudyError(f"{self.where}: '{key}' must not be empty")
        return value

    def texts(self, key: str, required: bool = False) -> tuple[str, ...] | None:
        value = self._get(key, list, "a list of strings", required)
        if value is None:
            return None
        if not all(isinstance(v, str) and v.strip() for v in value):
            raise StudyError(f"{self.where}: '{key}' must be a list of non-empty strings")
        return tuple(value)

    def episodes(self, key: str) -> EpisodeRange | None:
        value = self._get(key, list, "a list [lo, hi] of episode indices", False)
        if value is None:
            return None
        if not (len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                and 0 <= value[0] < value[1]):
            raise StudyError(f"{self.where}: '{key}' must be [lo, hi] with integers 0 <= lo < hi (half-open)")
        return (value[0], value[1])

    def flag(self, key: str) -> bool:
        return bool(self._get(key, bool, "true or false", False))

    def path(self, key: str, base: Path) -> Path | None:
        value = self.text(key)
        return None if value is None else base / Path(value).expanduser()

    def nested(self, key: str, parse) -> Any:
        value = self._get(key, dict, "an object", False)
        if value is None:
            return None
        return parse(_Fields(value, f"{self.where}: {key}", _NESTED_KEYS[key]))


_NESTED_KEYS = {
    "diversification": ("before", "after", "poses"),
    "wrist": ("before", "after", "poses"),
    "augmentation": ("pose", "before", "after", "sham", "selection_policies", *RANGE_KEYS),
    "swap": ("intervention", "control", "policy", "base", "source", "reverse", "reverse_control", *RANGE_KEYS),
    "wrist_masks": RANGE_KEYS,
    "sensitivity": ("open_loop", "risk", "sweep"),
    "composition": ("configurations",),
    "controls": ("scripted", "learned_prior", "swap"),
}
_CONTROLS_SWAP_KEYS = tuple(k for k in _NESTED_KEYS["swap"] if k != "policy")
"""The controls' swap: the study's swap keys but ``policy`` (each control is its own policy)."""


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PCA_SCHEMA = "handprior.pca/1"


def read_pca_map(study: Study) -> tuple[bytes | None, dict | None]:
    """The PCA pose map's PNG bytes and its ``handprior.pca/1`` JSON (``handprior.poses.pca_map``), each ``None``
    when the study names none."""
    png = None
    if study.pca_png is not None:
        png = _read_bytes(study, "pca_png")
        if not png.startswith(PNG_SIGNATURE):
            raise StudyError(f"{study.path}: pca_png {study.pca_png} is not a PNG file")
    doc = None
    if study.pca_json is not None:
        try:
            doc = json.loads(_read_bytes(study, "pca_json"))
        except ValueError as exc:
            raise StudyError(f"{study.path}: pca_json {study.pca_json} is not valid JSON ({exc})") from None
        points = doc.get("points") if isinstance(doc, dict) else None
        if not isinstance(points, list) or doc.get("schema") != PCA_SCHEMA or not all(
                isinstance(p, dict) and {"name", "kind", "pc1", "pc2"} <= set(p) for p in points):
            raise StudyError(f"{study.path}: pca_json {study.pca_json} is not a {PCA_SCHEMA} document with points "
                             "{name, kind, pc1, pc2}")
    return png, doc


def read_png(study: Study, key: str) -> bytes | None:
    """The PNG a study key names (``poses_png``: ``handprior poses render``'s grid), ``None`` when it names none."""
    if getattr(study, key) is None:
        return None
    png = _read_bytes(study, key)
    if not png.startswith(PNG_SIGNATURE):
        raise StudyError(f"{study.path}: {key} {getattr(study, key)} is not a PNG file")
    return png


def _read_bytes(study: Study, key: str) -> bytes:
    path = getattr(study, key)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise StudyError(f"{study.path}: {key} {path} cannot be read ({exc.strerror})") from None
