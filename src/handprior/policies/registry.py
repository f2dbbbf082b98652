"""``--policy [NAME=]SPEC``: parse a policy spec, and build the policy it names inside a worker.

Grammar::

    [NAME=]KIND[:TARGET][?OPTION=VALUE&OPTION=VALUE...]

    scripted[?hand=left&variation=0.5]         the scripted expert                  default name: scripted
    builtin:CKPT_DIR                           a built-in policy checkpoint         default name: CKPT_DIR's basename
    python:MODULE:FACTORY[?KEY=VALUE...]       your own policy class or factory     default name: FACTORY
    groot:tcp://HOST[:PORT][?OPTIONS]          a GR00T inference server (port 5555) default name: groot@HOST:PORT

Scripted options (``hand``, ``variation``, ``chunk``, ``seed``) are interpreted by ``ScriptedExpert.from_spec``.

``python:`` imports ``FACTORY`` (a class or function, dotted attributes allowed) from ``MODULE`` inside the worker
and calls it with the options as string keyword arguments; it must return an object with ``reset()`` and
``act(observation)`` (see :mod:`handprior.policies.base`); its class may define ``act_batch`` to answer several
episodes in one call (``eval --envs-per-worker``, :class:`~handprior.policies.base.BatchPolicy`). The module must be
importable in the workers.

GR00T options (see ``docs/groot.md``):

    layout=auto|n1.5|n1.5-obs|n1.6|n1.6-sim   request layout (short: n15, n15-obs, n16, n16-sim); auto (default)
                            detects it
    jpeg=QUALITY            send video frames as JPEG of this quality 1..100 (n1.5-obs servers decode them)
    arrays=npy|msgpack-numpy  how arrays travel (default: as the server's modality config shows, else npy)
    cameras=SRC=DST,...     complete camera mapping, handprior camera → server camera name
                            (default: each of cam_high, cam_left_wrist, cam_right_wrist under its own name)
    timeout=SECONDS         send and receive timeout per request (default 15)
    token=TOKEN             API token the server checks
    token_env=VAR           read the API token from environment variable VAR (keeps it out of ``ps`` and logs)

NAME may use letters, digits and ``_ . @ + - : [ ]`` (a NAME with ``:`` must be followed by a SPEC). Option
values are percent-decoded (``%26`` for ``&``); a ``?`` always starts the options, so a target cannot hold one.

A :class:`PolicySpec` is a plain picklable value: the CLI parses it in the parent process, the evaluation
engine ships it to worker processes, and each worker calls :func:`make_policy`. Factories are found by import
path and imported only then, so parsing never imports torch or the simulator.
"""

from __future__ import annotations

import importlib
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable
from urllib.parse import quote, unquote, urlsplit

from handprior.errors import InputError
from handprior.policies.base import SCRIPTED_EXPERT_MODULE, Policy

GROOT_DEFAULT_PORT = 5555
"""Port of a GR00T inference server when the spec gives none (GR00T's own default)."""

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.@+:\[\]-]*")  # ':' and brackets for "groot@HOST:PORT"
_SPEC = re.compile(r"(?P<kind>[a-z]+)(?::(?P<target>[^?]*))?(?:\?(?P<query>.*))?", re.DOTALL)
_SECRET_OPTIONS = frozenset({"token"})


@dataclass(frozen=True, repr=False)
class PolicySpec:
    """One parsed ``--policy`` argument.

    Attributes:
        name: label of the policy in the rollout store, metrics and report.
        kind: ``scripted``, ``builtin`` or ``groot``.
        target: normalized target: ``""`` for ``scripted``, the checkpoint directory for ``builtin``,
            ``tcp://HOST:PORT`` for ``groot``.
        options: raw option strings, validated for the kind at parse time.
    """

    name: str
    kind: str
    target: str = ""
    options: dict[str, str] = field(default_factory=dict, hash=False)

    def __str__(self) -> str:
        """The canonical ``NAME=SPEC`` text, with secrets such as ``token`` shown as ``***``."""
        text = f"{self.name}={self.kind}" + (f":{self.target}" if self.target else "")
        if self.options:
            shown = {k: "***" if k in _SECRET_OPTIONS else quote(v, safe="=,:/@.") for k, v in self.options.items()}
            text += "?" + "&".join(f"{k}={v}" for k, v in shown.items())
        return text

    def __repr__(self) -> str:
        return f"PolicySpec({str(self)!r})"


@dataclass(frozen=True)
class PolicyKind:
    """How one ``KIND`` is parsed and built.

    Attributes:
        factory: ``"module:Attr.path"`` of a callable ``(spec, **context) -> Policy``, imported by
            :func:`make_policy` only.
        target: normalizes and validates the target (raising ``ValueError``); ``None`` if the kind takes none.
        default_name: the policy name when the spec gives none, from the normalized target.
        options: the option names the kind accepts (``None``: any).
        check: ``"module:Attr.path"`` of a callable ``(spec) -> object`` that validates option values at parse
            time (raising ``ValueError``), or ``None``.
    """

    factory: str
    target: Callable[[str], str] | None
    default_name: Callable[[str], str]
    options: tuple[str, ...] | None = ()
    check: str | None = None


def _checkpoint_dir(target: str) -> str:
    path = os.path.expanduser(target).rstrip("/")
    if not path:
        raise InputError("builtin needs a checkpoint directory: builtin:CKPT_DIR")
    return path


def _python_factory(target: str) -> str:
    module, sep, attribute = target.partition(":")
    if not sep or not module or not attribute or not all(p.isidentifier() for p in module.split(".") + attribute.split(".")):
        raise InputError(f"expected python:MODULE:FACTORY (e.g. python:mypkg.policies:MyPolicy), got {target!r}")
    return target


def build_python_policy(spec: "PolicySpec", **context: Any) -> Policy:
    """Import and call the factory a ``python:MODULE:FACTORY`` spec names, with its options as keywords."""
    return _resolve(spec.target)(**spec.options)


def _groot_address(target: str) -> str:
    form = "expected groot:tcp://HOST[:PORT]"
    parts = urlsplit(target)
    if parts.scheme != "tcp" or not parts.hostname or parts.path or parts.fragment or parts.username:
        raise InputError(f"{form}, got {target!r}")
    try:
        port = parts.port or GROOT_DEFAULT_PORT
    except ValueError:
        raise InputError(f"{form}: bad port in {target!r}") from None
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    return f"tcp://{host}:{port}"


POLICY_KINDS: dict[str, PolicyKind] = {
    "scripted": PolicyKind(
        factory=f"{SCRIPTED_EXPERT_MODULE}:ScriptedExpert.from_spec",
        target=None,
        default_name=lambda target: "scripted",
        options=("hand", "variation", "chunk", "seed"),  # read by ScriptedExpert.from_spec
    ),
    "builtin": PolicyKind(
        factory="handprior.policies.builtin:BuiltinPolicy.from_spec",
        target=_checkpoint_dir,
        default_name=lambda target: os.path.basename(target),
    ),
    "python": PolicyKind(
        factory="handprior.policies.registry:build_python_policy",
        target=_python_factory,
        default_name=lambda target: target.rpartition(":")[2].rpartition(".")[2],
        options=None,
    ),
    "groot": PolicyKind(
        factory="handprior.policies.groot:GrootPolicy.from_spec",
        target=_groot_address,
        default_name=lambda target: "groot@" + target.removeprefix("tcp://"),
        options=("layout", "cameras", "timeout", "token", "token_env", "jpeg", "arrays"),
        check="handprior.policies.groot_config:GrootConfig.from_spec",
    ),
}
"""The registry: kind → how to parse and build it."""

_KIND_START = re.compile(rf"(?:{'|'.join(POLICY_KINDS)})(?:$|[:?])")


def _split_name(text: str) -> tuple[str | None, str]:
    # "=" also occurs inside SPECs (options, odd paths), but always after a ':' or '?'. So the text before the
    # first "=" is a NAME if it is a valid name without ':', or, like "groot@HOST:PORT", one followed by a SPEC.
    head, sep, rest = text.partition("=")
    if sep and _NAME.fullmatch(head) and (":" not in head or _KIND_START.match(rest)):
        return head, rest
    return None, text


def _parse_options(query: str, kind_name: str, kind: PolicyKind) -> dict[str, str]:
    options: dict[str, str] = {}
    for part in query.split("&"):
        key, sep, value = part.partition("=")
        if not key or not sep:
            raise InputError(f"option {part!r} is not OPTION=VALUE")
        if kind.options is not None and key not in kind.options:
            allowed = ", ".join(kind.options) if kind.options else "none"
            raise InputError(f"{kind_name} has no option {key!r} (options: {allowed})")
        if key in options:
            raise InputError(f"option {key!r} given twice")
        options[key] = unquote(value)
    return options


def parse_policy_spec(text: str) -> PolicySpec:
    """Parse one ``--policy [NAME=]SPEC`` argument.

    Raises ``ValueError`` naming the bad spec and what is wrong with it.
    """
    try:
        name, body = _split_name(text.strip())
        match = _SPEC.fullmatch(body)
        head, sep, rest = text.strip().partition("=")
        looks_named = sep and _KIND_START.match(rest) and not _KIND_START.match(head)
        if name is None and looks_named and not _NAME.fullmatch(head):
            raise InputError(f"bad policy name {head!r}: a NAME starts with a letter or digit and may use letters, "
                             "digits and _ . @ + - : [ ]")
        if match is None or match["kind"] not in POLICY_KINDS:
            known = ", ".join(POLICY_KINDS)
            raise InputError(f"unknown policy kind (expected one of {known}: scripted | builtin:CKPT_DIR | "
                             f"groot:tcp://HOST:PORT | python:MODULE:FACTORY)")
        kind_name, raw_target, query = match["kind"], match["target"], match["query"]
        kind = POLICY_KINDS[kind_name]
        if kind.target is None:
            if raw_target is not None:
                raise InputError(f"{kind_name} takes no target")
            target = ""
        else:
            if not raw_target:
                raise InputError(f"{kind_name} needs a target after '{kind_name}:'")
            target = kind.target(raw_target)
        options = _parse_options(query, kind_name, kind) if query is not None else {}
        if name is None:
            name = kind.default_name(target)
            if not _NAME.fullmatch(name):
                raise InputError(f"cannot derive a policy name from {target!r}; give one: NAME={body}")
        spec = PolicySpec(name=name, kind=kind_name, target=target, options=options)
        if kind.check is not None:
            _resolve(kind.check)(spec)
    except ValueError as exc:
        raise InputError(f"bad --policy {text!r}: {exc}") from None
    return spec


def parse_policy_specs(texts: Iterable[str]) -> list[PolicySpec]:
    """Parse repeated ``--policy`` arguments; names must be unique (``ValueError`` otherwise)."""
    specs = [parse_policy_spec(text) for text in texts]
    seen: dict[str, PolicySpec] = {}
    for spec in specs:
        if spec.name in seen:
            raise InputError(
                f"--policy {seen[spec.name]} and --policy {spec} share the name {spec.name!r}; "
                "name them apart with NAME=SPEC"
            )
        seen[spec.name] = spec
    return specs


def _resolve(path: str) -> Callable[..., Any]:
    module_name, _, attributes = path.partition(":")
    module = importlib.import_module(module_name)
    obj: Any = module
    for attribute in attributes.split("."):
        obj = getattr(obj, attribute)
    return obj


def make_policy(spec: PolicySpec, **context: Any) -> Policy:
    """Build the policy ``spec`` names (call this inside the worker process that runs it).

    ``context`` is passed to the kind's factory as keyword arguments (e.g. what the engine knows about the
    run); factories ignore what they do not use. Raises ``ValueError`` for an unknown kind and ``ImportError``
    naming the module when the kind's implementation cannot be imported.
    """
    kind = POLICY_KINDS.get(spec.kind)
    if kind is None:
        raise InputError(f"policy {spec.name!r} has unknown kind {spec.kind!r} (known: {', '.join(POLICY_KINDS)})")
    try:
        factory = _resolve(kind.factory)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"policy {spec.name!r} of kind {spec.kind!r} needs {kind.factory}: {exc}") from exc
    return factory(spec, **context)
