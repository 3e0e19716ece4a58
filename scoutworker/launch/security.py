"""The secure deployment profile: a development CA and certificates, and Zenoh access control from the manifests.

Every process of a secure deployment holds a certificate whose common name is its role (``planner``,
``operator``, ``router-base`` ...), signed by one CA, and every link is TLS with mutual authentication, so a
client without a certificate of that CA cannot connect at all. Each router then allows a role only what its
manifest says the role does (``publishes``/``subscribes``), by certificate common name, and denies everything
else (Zenoh's ``access_control``): only the planner may put scout goals, only the operator missions, and the
recorder and the live Foxglove server read everything and write nothing. What a router sees of the other host
group arrives through the other group's router, so that router's certificate gets the rights of the processes
behind it.

``scoutworker certs DIR`` writes the CA and one certificate per role (ECDSA P-256, one year); keep
``ca.key`` off the robots. For a real deployment use your own PKI: the file names are all that matter.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from scoutworker.launch.manifest import Manifest
from scoutworker.protocol.keys import EVERY_KEY, any_mission
from scoutworker.protocol.session import CA_CERTIFICATE

__all__ = ["QUERYABLE", "ROLES", "SecurityError", "access_control", "identity", "make_certificates",
           "write_access_control"]

#: Roles that read every key of the mission and write none: the recorder, the live Foxglove server.
READS_ALL = frozenset({"recorder", "foxglove"})

#: Every role of the shipped manifests: the two routers, the services and the operator.
ROLES = ("router-base", "router-robot", "bridge", "mapper", "planner", "validator", "recorder", "foxglove",
         "operator")
#: Keys that are also served as queryables: publishing one means answering queries on it, subscribing to one
#: means asking it (manifest convention, deploy/local.yaml).
QUERYABLE = frozenset({"mission", "map/snapshot", "scout/graph/snapshot"})
_VALID_DAYS = 365


class SecurityError(ValueError):
    """A manifest the access control cannot be made for, or certificates that cannot be made; one line."""


def identity(name: str, host: str) -> str:
    """The certificate role of process ``name`` on host group ``host`` (routers are one per host)."""
    return f"router-{host}" if name == "router" else name


def make_certificates(directory: str | Path, roles: Iterable[str] = ROLES, hosts: Sequence[str] = (),
                      days: int = _VALID_DAYS) -> list[Path]:
    """Write a development CA (kept if ``directory`` has one) and a certificate + key per role; returns the files
    written. ``hosts``: the names and addresses the routers are reached at besides localhost and 127.0.0.1 (the
    TLS client checks the endpoint's host against them)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    d = Path(directory).expanduser()
    d.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)
    until = now + datetime.timedelta(days=int(days))
    pem = serialization.Encoding.PEM

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "scoutworker"),
                          x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def write_key(path: Path, key) -> None:
        data = key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
        if path.exists():
            path.unlink()
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)    # never readable by others
        with os.fdopen(fd, "wb") as f:
            f.write(data)

    written: list[Path] = []
    ca_pem, ca_key_path = d / CA_CERTIFICATE, d / "ca.key"
    if ca_pem.is_file() and ca_key_path.is_file():
        ca_key = serialization.load_pem_private_key(ca_key_path.read_bytes(), password=None)
        ca = x509.load_pem_x509_certificate(ca_pem.read_bytes())
    elif ca_pem.is_file():
        raise SecurityError(f"{ca_pem} is there without ca.key: make the certificates where the CA's key is (a new "
                            "CA here would cut this machine off from the others); remove ca.pem for a new CA")
    else:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        subject = name("scoutworker development CA")
        ca = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(ca_key.public_key())
              .serial_number(x509.random_serial_number()).not_valid_before(now).not_valid_after(until)
              .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
              .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                           content_commitment=False, key_encipherment=False, data_encipherment=False,
                                           key_agreement=False, encipher_only=False, decipher_only=False),
                             critical=True)
              .sign(ca_key, hashes.SHA256()))
        write_key(ca_key_path, ca_key)
        ca_pem.write_bytes(ca.public_bytes(pem))
        written += [ca_pem, ca_key_path]
    alt: list[x509.GeneralName] = [x509.DNSName("localhost")]
    for host in ("127.0.0.1", *hosts):
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            alt.append(x509.DNSName(host))
    for role in roles:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder().subject_name(name(role)).issuer_name(ca.subject)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(now).not_valid_after(until)
                .add_extension(x509.SubjectAlternativeName(alt), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .sign(ca_key, hashes.SHA256()))
        write_key(d / f"{role}.key", key)
        (d / f"{role}.pem").write_bytes(cert.public_bytes(pem))
        written += [d / f"{role}.pem", d / f"{role}.key"]
    return written


# -- access control ---------------------------------------------------------------------------------------------
def _role_rules(role: str, publishes: Iterable[str], subscribes: Iterable[str], *, reads_all: bool = False,
                watches_alive: bool = False, tokens: Iterable[str] = ()) -> list[dict]:
    """Zenoh ACL rules (ingress: what the role sends the router; egress: what the router sends it) of one role."""
    key = any_mission

    pubs, subs = sorted(set(publishes)), sorted(set(subscribes))
    rules: list[tuple[str, list[str], list[str]]] = []        # (flow, messages, key_exprs)
    if pubs:
        rules.append(("ingress", ["put"], [key(s) for s in pubs]))
        rules.append(("egress", ["declare_subscriber"], [key(s) for s in pubs]))
    served = [s for s in pubs if s in QUERYABLE]
    if served:
        rules.append(("ingress", ["declare_queryable", "reply"], [key(s) for s in served]))
        rules.append(("egress", ["query"], [key(s) for s in served]))
    if subs:
        rules.append(("ingress", ["declare_subscriber"], [key(s) for s in subs]))
        rules.append(("egress", ["put"], [key(s) for s in subs]))
    asked = [s for s in subs if s in QUERYABLE]
    if asked:
        rules.append(("ingress", ["query"], [key(s) for s in asked]))
        rules.append(("egress", ["reply", "declare_queryable"], [key(s) for s in asked]))
    if reads_all:
        rules.append(("ingress", ["declare_subscriber"], [EVERY_KEY]))
        rules.append(("egress", ["put"], [EVERY_KEY]))
    if tokens:
        # alive, and the protocol version it speaks (any version: a mismatch must reach the check that names it);
        # each service reads the others' versions when it comes up (names only, no payload)
        rules.append(("ingress", ["liveliness_token"],
                      [key(f"{kind}/{t}") for t in sorted(tokens) for kind in ("alive", "protocol/*")]))
        rules.append(("ingress", ["liveliness_query"], [key("protocol/*/*")]))
        rules.append(("egress", ["liveliness_token", "reply"], [key("protocol/*/*")]))
    if watches_alive:
        rules.append(("ingress", ["liveliness_query", "declare_liveliness_subscriber"],
                      [key("alive/*"), key("protocol/*/*")]))
        rules.append(("egress", ["liveliness_token", "reply"], [key("alive/*"), key("protocol/*/*")]))
    return [{"id": f"{role}:{i}", "messages": messages, "flows": [flow], "permission": "allow",
             "key_exprs": exprs} for i, (flow, messages, exprs) in enumerate(rules)]


def _roles_of(manifest: Manifest) -> dict[str, dict]:
    """role -> publishes, subscribes and flags of the processes of ``manifest`` and its operator."""
    roles: dict[str, dict] = {}
    for p in manifest.processes.values():
        if p.name == "router":
            continue
        roles[p.name] = {"publishes": set(p.publishes), "subscribes": set(p.subscribes),
                         "reads_all": p.name in READS_ALL, "watches_alive": False, "tokens": {p.name}}
    if manifest.operator.get("publishes") or manifest.operator.get("subscribes"):
        roles["operator"] = {"publishes": set(manifest.operator.get("publishes", {})),
                             "subscribes": set(manifest.operator.get("subscribes", {})), "reads_all": False,
                             "watches_alive": True, "tokens": set()}
    return roles


def _merged(roles: Mapping[str, dict]) -> dict:
    """The rights of everything behind another router, as that router's role."""
    out = {"publishes": set(), "subscribes": set(), "reads_all": False, "watches_alive": False, "tokens": set()}
    for r in roles.values():
        out["publishes"] |= r["publishes"]
        out["subscribes"] |= r["subscribes"]
        out["reads_all"] |= r["reads_all"]
        out["watches_alive"] |= r["watches_alive"]
        out["tokens"] |= r["tokens"]
    return out


def access_control(manifest: Manifest, peers: Sequence[Manifest] = ()) -> dict:
    """The ``access_control`` block of the router of ``manifest``: deny by default; each process of the manifest
    (its clients) and the operator allowed what the manifest lists for it; the router of each peer manifest
    allowed what the processes behind it do."""
    router = manifest.processes.get("router")
    if router is None:
        raise SecurityError(f"{manifest.name}: no router in the manifest to hold the access control")
    grants = _roles_of(manifest)                     # every process of a manifest is a client of its router
    for peer in peers:
        peer_router = peer.processes.get("router")
        if peer_router is not None:
            grants[identity("router", peer_router.host)] = _merged(_roles_of(peer))
    rules, subjects, policies = [], [], []
    for role, g in grants.items():
        mine = _role_rules(role, g["publishes"], g["subscribes"], reads_all=g["reads_all"],
                           watches_alive=g["watches_alive"], tokens=g["tokens"])
        rules += mine
        subjects.append({"id": role, "cert_common_names": [role]})
        policies.append({"id": role, "rules": [r["id"] for r in mine], "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def write_access_control(path: str | Path, manifest: Manifest, peers: Sequence[Manifest] = ()) -> Path:
    """Write :func:`access_control` as JSON (a valid json5 value for ``--acl``); returns the path."""
    path = Path(path)
    path.write_text(json.dumps(access_control(manifest, peers), indent=1))
    return path
