"""Launch manifests (YAML): which processes run, with which parameters, on which host group, on which keys."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

import scoutworker.deploy
from scoutworker.protocol.keys import KEY_TYPES
from scoutworker.sim.scenario import names_a_file

__all__ = ["HOST_GROUPS", "KNOWN_SERVICES", "Manifest", "ManifestError", "ProcessSpec", "check_edges",
           "load_manifest", "load_peers", "parse_manifest"]

log = logging.getLogger(__name__)

#: Service name -> Python module run as ``python -m <module>``.
KNOWN_SERVICES: Mapping[str, str] = {
    name: f"scoutworker.services.{name}" for name in ("router", "bridge", "mapper", "planner", "validator", "recorder",
                                                          "foxglove")}
#: Host groups a process can belong to.
HOST_GROUPS = ("robot", "base")
_PROCESS_FIELDS = frozenset({"host", "parameters", "publishes", "subscribes", "respawn", "respawn_limit",
                             "optional"})
_TOP_FIELDS = frozenset({"name", "description", "extends", "peers", "zenoh", "operator", "processes"})
_ZENOH_FIELDS = frozenset({"connect", "listen", "config", "certs"})
#: How many manifests one may extend in a chain.
_MAX_EXTENDS = 4


class ManifestError(ValueError):
    """A launch manifest that does not parse or does not validate; the message is one line."""


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a manifest.

    Attributes
    ----------
    name
        Service name (a key of :data:`KNOWN_SERVICES`).
    host
        Host group, ``robot`` or ``base``.
    parameters
        The service's parameter block; each becomes a ``--flag value`` of its command line.
    publishes, subscribes
        Key suffix (after ``sw/<mission>/``) -> message type tag.
    respawn, respawn_limit
        Restart the process when it dies, at most ``respawn_limit`` times (like ros2 launch).
    optional
        Only started on request (the recorder: with ``--record``; the live Foxglove server: with ``--foxglove``).
    """

    name: str
    host: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    publishes: Mapping[str, str] = field(default_factory=dict)
    subscribes: Mapping[str, str] = field(default_factory=dict)
    respawn: bool = False
    respawn_limit: int = 3
    optional: bool = False

    @property
    def module(self) -> str:
        """The module run as ``python -m``."""
        return KNOWN_SERVICES[self.name]

    def arguments(self) -> list[str]:
        """The parameter block as command-line flags (``log_level: INFO`` -> ``--log-level INFO``)."""
        argv: list[str] = []
        for key, value in self.parameters.items():
            flag = "--" + key.replace("_", "-")
            if value is True:
                argv.append(flag)
            elif value is False or value is None:
                continue
            elif isinstance(value, list):
                for item in value:
                    argv += [flag, str(item)]
            else:
                argv += [flag, str(value)]
        return argv


@dataclass(frozen=True)
class Manifest:
    """A parsed, validated launch manifest.

    Attributes
    ----------
    name
        Manifest name.
    path
        File it was read from (None when parsed from a string).
    processes
        Service name -> :class:`ProcessSpec`, in file order.
    operator
        Keys the operator side (``scoutworker launch --scenario`` / ``scoutworker start``) publishes
        and subscribes, as ``{"publishes": {...}, "subscribes": {...}}``.
    zenoh
        Session settings of the manifest's processes: ``connect``/``listen`` endpoint lists, ``config`` file and
        ``certs`` directory (TLS with mutual authentication and access control, scoutworker/launch/security.py), both
        resolved relative to the manifest.
    peers
        Manifests of the other host groups of one deployment (robot <-> base), resolved relative to this
        one; ``scoutworker launch`` checks the edges of this manifest together with its peers.
    """

    name: str
    path: Path | None
    processes: Mapping[str, ProcessSpec]
    operator: Mapping[str, Mapping[str, str]]
    zenoh: Mapping[str, Any]
    peers: tuple[Path, ...] = ()

    def hosts(self) -> set[str]:
        """The host groups of this manifest's processes."""
        return {p.host for p in self.processes.values()}


def with_parameters(manifest: Manifest, overrides: list[str]) -> Manifest:
    """The manifest with ``PROCESS.NAME=VALUE`` overrides of its parameter blocks (``scoutworker launch --param``,
    as ``ros2 launch`` takes ``name:=value``): VALUE is read as YAML (``true``, ``10``, ``streaming``); each bad one
    is one :class:`ManifestError` line."""
    processes = dict(manifest.processes)
    for text in overrides:
        target, eq, value = text.partition("=")
        process, dot, name = target.partition(".")
        if not (eq and dot and process and name):
            raise ManifestError(f"--param {text!r}: expected PROCESS.NAME=VALUE (bridge.scan_mode=streaming)")
        if process not in processes:
            raise ManifestError(f"--param {text!r}: {manifest.name} has no process {process!r} "
                                f"(it has {', '.join(processes)})")
        try:
            parsed = yaml.safe_load(value) if value.strip() else ""
        except yaml.YAMLError:
            parsed = value
        if not isinstance(parsed, (str, int, float, bool)) or (isinstance(parsed, bool)
                                                              and value.strip().lower() not in ("true", "false")):
            parsed = value                               # a list, a map, or yes/on/no/off: the text as given
        spec = processes[process]
        processes[process] = replace(spec, parameters={**spec.parameters, name: parsed})
    return replace(manifest, processes=processes)


#: The manifests that ship with the package (``scoutworker launch local`` from any folder).
SHIPPED_MANIFESTS = Path(scoutworker.deploy.__file__).resolve().parent


def shipped_manifests() -> dict[str, Path]:
    """Name -> file of every shipped launch manifest."""
    return {p.stem: p for p in sorted(SHIPPED_MANIFESTS.glob("*.yaml"))}


def load_manifest(path: str | Path) -> Manifest:
    """Read and validate a manifest file, or a shipped manifest by name (``local``, ``robot``, ``base``,
    ``secure-local``, ...); every problem is one :class:`ManifestError` line."""
    if not names_a_file(path):
        path = Path(path)
        shipped = shipped_manifests()
        if path.name not in shipped:
            raise ManifestError(f"cannot read manifest {path}: no such file, and no shipped manifest of that name "
                                f"(shipped: {', '.join(shipped)})")
        path = shipped[path.name]
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ManifestError(f"cannot read manifest {path}: {exc.strerror}") from None
    return parse_manifest(text, path)


def load_peers(manifest: Manifest) -> list[Manifest]:
    """Load the ``peers`` of ``manifest`` (their own peers are not followed)."""
    return [load_manifest(p) for p in manifest.peers]


def _document(text: str, where: str) -> dict:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ManifestError(f"{where}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(doc, dict):
        raise ManifestError(f"{where}: a manifest is a mapping with a 'processes' block")
    _no_unknown(where, "manifest", doc, _TOP_FIELDS)
    return doc


def _extended(doc: dict, path: Path | None, where: str, depth: int = 0) -> dict:
    """``doc`` over the manifest it ``extends`` (relative to it): each top-level field of ``doc`` replaces the
    base's, and relative files of the base stay anchored at the base's folder."""
    if "extends" not in doc:
        return doc
    if depth >= _MAX_EXTENDS:
        raise ManifestError(f"{where}: extends: more than {_MAX_EXTENDS} manifests deep")
    name = doc["extends"]
    if not isinstance(name, str) or not name:
        raise ManifestError(f"{where}: extends: must name a manifest file")
    base_path = ((path.parent if path is not None else Path.cwd()) / name).resolve()
    try:
        base_text = base_path.read_text()
    except OSError as exc:
        raise ManifestError(f"{where}: extends: cannot read {base_path}: {exc.strerror}") from None
    base = _extended(_document(base_text, str(base_path)), base_path, str(base_path), depth + 1)
    here = path.parent.resolve() if path is not None else Path.cwd()
    if base_path.parent != here:                   # the base's relative files, seen from here
        for name in ("config", "certs"):
            value = (base.get("zenoh") or {}).get(name)
            if isinstance(value, str) and not Path(value).expanduser().is_absolute():
                base["zenoh"][name] = str(base_path.parent / value)
        base["peers"] = [str(base_path.parent / p) for p in base.get("peers") or [] if isinstance(p, str)]
    merged = {**base, **{k: v for k, v in doc.items() if k != "extends"}}
    return merged


def parse_manifest(text: str, path: Path | None = None) -> Manifest:
    """Parse and validate manifest YAML ``text`` (``path`` names it in errors and anchors relative files)."""
    where = str(path) if path is not None else "<manifest>"
    doc = _extended(_document(text, where), path, where)
    raw_procs = doc.get("processes")
    if not isinstance(raw_procs, dict) or not raw_procs:
        raise ManifestError(f"{where}: 'processes' must be a non-empty mapping of service name -> block")
    processes = {name: _process(where, name, block) for name, block in raw_procs.items()}
    operator = doc.get("operator") or {}
    if not isinstance(operator, dict):
        raise ManifestError(f"{where}: operator: must be a mapping")
    _no_unknown(where, "operator", operator, {"publishes", "subscribes"})
    op = {kind: _keys(where, "operator", kind, operator.get(kind)) for kind in ("publishes", "subscribes")}
    zenoh_block = doc.get("zenoh") or {}
    if not isinstance(zenoh_block, dict):
        raise ManifestError(f"{where}: zenoh: must be a mapping")
    _no_unknown(where, "zenoh", zenoh_block, _ZENOH_FIELDS)
    zenoh_conf: dict[str, Any] = {}
    for kind in ("connect", "listen"):
        value = zenoh_block.get(kind)
        if value is not None:
            zenoh_conf[kind] = [value] if isinstance(value, str) else [str(v) for v in value]
    for name in ("config", "certs"):
        if zenoh_block.get(name):
            base = path.parent if path is not None else Path.cwd()
            zenoh_conf[name] = str((base / Path(str(zenoh_block[name])).expanduser()).resolve())
    peers = doc.get("peers") or []
    if not isinstance(peers, list) or not all(isinstance(p, str) and p for p in peers):
        raise ManifestError(f"{where}: peers: must be a list of manifest paths")
    base = path.parent if path is not None else Path.cwd()
    return Manifest(str(doc.get("name") or (path.stem if path else "manifest")), path, processes, op, zenoh_conf,
                    tuple((base / p).resolve() for p in peers))


def check_edges(manifests: Manifest | Iterable[Manifest]) -> None:
    """Check that every subscription has a publisher of the same message type (over all given manifests).

    Raises
    ------
    ManifestError
        Naming the first subscriber whose key has no publisher, or a publisher of another type.
    """
    group = [manifests] if isinstance(manifests, Manifest) else list(manifests)
    publishers: dict[str, dict[str, str]] = {}             # suffix -> type tag -> publisher
    subscribers: list[tuple[str, str, str]] = []
    for m in group:
        ends = [(p.name, p.publishes, p.subscribes) for p in m.processes.values()]
        ends.append(("operator", m.operator.get("publishes", {}), m.operator.get("subscribes", {})))
        for who, pubs, subs in ends:
            for suffix, tag in pubs.items():
                publishers.setdefault(suffix, {}).setdefault(tag, who)
            subscribers += [(who, suffix, tag) for suffix, tag in subs.items()]
    for suffix, offered in publishers.items():
        for tag, who in offered.items():
            if tag != KEY_TYPES[suffix].TYPE:
                raise ManifestError(f"{who} publishes {suffix} as {tag} but that key carries "
                                    f"{KEY_TYPES[suffix].TYPE}")
    for who, suffix, tag in subscribers:
        offered = publishers.get(suffix)
        if not offered:
            raise ManifestError(f"{who} subscribes to {suffix} ({tag}) but no process publishes it")
        if tag not in offered:
            other, by = next(iter(offered.items()))
            raise ManifestError(f"{who} subscribes to {suffix} as {tag} but {by} publishes {other}")


def _process(where: str, name: Any, block: Any) -> ProcessSpec:
    if name not in KNOWN_SERVICES:
        raise ManifestError(f"{where}: unknown service {name!r} (one of {', '.join(KNOWN_SERVICES)})")
    block = block or {}
    if not isinstance(block, dict):
        raise ManifestError(f"{where}: processes.{name}: must be a mapping")
    _no_unknown(where, f"processes.{name}", block, _PROCESS_FIELDS)
    host = block.get("host")
    if host not in HOST_GROUPS:
        raise ManifestError(f"{where}: processes.{name}.host: must be one of {', '.join(HOST_GROUPS)}, got {host!r}")
    params = block.get("parameters") or {}
    if not isinstance(params, dict):
        raise ManifestError(f"{where}: processes.{name}.parameters: must be a mapping")
    limit = block.get("respawn_limit", 3)
    if not isinstance(limit, int) or isinstance(limit, bool) or limit < 0:
        raise ManifestError(f"{where}: processes.{name}.respawn_limit: must be an integer >= 0, got {limit!r}")
    return ProcessSpec(name=name, host=host, parameters=dict(params),
                       publishes=_keys(where, f"processes.{name}", "publishes", block.get("publishes")),
                       subscribes=_keys(where, f"processes.{name}", "subscribes", block.get("subscribes")),
                       respawn=bool(block.get("respawn", False)), respawn_limit=limit,
                       optional=bool(block.get("optional", False)))


def _keys(where: str, owner: str, kind: str, block: Any) -> dict[str, str]:
    """Validate a ``publishes``/``subscribes`` block: known key suffixes carrying their protocol type tag."""
    if block is None:
        return {}
    if not isinstance(block, dict):
        raise ManifestError(f"{where}: {owner}.{kind}: must map key suffixes to message type tags")
    known_tags = {cls.TYPE for cls in KEY_TYPES.values()}
    for suffix, tag in block.items():
        if suffix not in KEY_TYPES:
            raise ManifestError(f"{where}: {owner}.{kind}: unknown key suffix {suffix!r}")
        if tag not in known_tags:
            raise ManifestError(f"{where}: {owner}.{kind}.{suffix}: unknown message type {tag!r}")
    return dict(block)


def _no_unknown(where: str, owner: str, block: dict, allowed: Iterable[str]) -> None:
    unknown = sorted(map(str, set(block) - set(allowed)))
    if unknown:
        raise ManifestError(f"{where}: {owner}: unknown field {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")
