"""Who may talk to a sweep's Dask cluster (imported only where Dask runs).

Dask's messages are pickles: whoever can connect to a scheduler or a worker runs code there as
its user, and a peer's answers are unpickled by the driver. So:

- the local cluster (:func:`temporary`) uses Dask's temporary TLS credentials
  (``distributed.Security.temporary``: a self-signed certificate and key made in memory for
  this cluster alone, handed to the worker processes through their start-up pipe, never written
  where another user can read them; TLS 1.3). Every connection must present that certificate:
  another local user cannot run code on the scheduler or the workers, or read their results.
- a remote scheduler (:func:`scheduler_security`) must be ``tls://`` (or ``wss://``), with the
  CA, certificate and key of ``--dask-security`` (:func:`load`) or of Dask's own configuration
  (``distributed.comm.tls.*``); any other address (``tcp://``, no scheme, ``ws://``, ``ucx://``)
  is refused unless ``insecure`` (``--insecure``) is given.

docs/sweep.md ("Security") says what a malicious scheduler or worker can still do.
"""

from __future__ import annotations

import os
import ssl
import stat
from dataclasses import dataclass
from pathlib import Path

#: schemes of Dask addresses whose connections are TLS, authenticated both ways
SECURE_SCHEMES = ("tls", "wss")
#: the oldest TLS version the sweep's connections accept (the local cluster's, a
#: ``--dask-security`` client's): 1.3, as the bus's
MIN_TLS = ssl.TLSVersion.TLSv1_3
#: the keys of a Dask configuration file that ``--dask-security FILE`` reads (the client's side)
CONFIG_KEYS = ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert",
               "distributed.comm.tls.client.key")  # fmt: skip

FLAG = "--dask-security"


@dataclass
class ClusterSecurity:
    """A ``distributed.Security`` and how it was obtained (recorded in ``sweep.json``)."""

    security: object  # distributed.Security | None (no TLS: --insecure)
    description: str


def scheme(address: str) -> str:
    """The scheme of a Dask address (``tcp`` when it names none, as Dask reads it)."""
    return address.split("://", 1)[0].lower() if "://" in address else "tcp"


def temporary() -> ClusterSecurity:
    """Fresh credentials for a local cluster (Dask's ``Security.temporary``, TLS 1.3 only)."""
    from distributed import Security

    return ClusterSecurity(Security.temporary(tls_min_version=MIN_TLS),
                           "tls (temporary credentials of this cluster, in memory)")  # fmt: skip


def load(spec: str, flag: str = FLAG) -> ClusterSecurity:
    """The client's credentials for a remote ``tls://`` scheduler: ``spec`` is a Dask
    configuration file (``.yaml``/``.yml``: ``distributed.comm.tls.ca-file``,
    ``distributed.comm.tls.client.cert`` and ``.key``; relative paths are relative to the
    file; its other settings are not read) or ``CA,CERT[,KEY]`` (PEM files; without KEY the
    key is in CERT). The key file must be readable by its owner only. Each fault is one line
    naming ``flag`` (and the file's key)."""
    spec = str(spec).strip()
    if not spec:
        raise ValueError(f"{flag}: expected a Dask configuration file (.yaml) or CA,CERT[,KEY]")
    if spec.lower().endswith((".yaml", ".yml")):
        ca, cert, key = _from_config(Path(spec), flag)
        source = f"{flag} {spec}"
    else:
        parts = [p.strip() for p in spec.split(",")]
        if len(parts) not in (2, 3) or not all(parts):
            raise ValueError(f"{flag}: expected a Dask configuration file (.yaml) or CA,CERT[,KEY] "
                             f"(2 or 3 comma-separated PEM files), got {spec!r}")  # fmt: skip
        ca = _pem(Path(parts[0]), f"{flag} (CA)")
        cert = _pem(Path(parts[1]), f"{flag} (CERT)")
        key = _pem(Path(parts[2]), f"{flag} (KEY)") if len(parts) == 3 else None
        source = f"{flag} CA,CERT{',KEY' if key else ''}"
    return ClusterSecurity(_client_security(ca, cert, key, flag), f"tls ({source})")


def scheduler_security(address: str, given: ClusterSecurity | None,
                       insecure: bool) -> ClusterSecurity:  # fmt: skip
    """The security of a connection to the scheduler at ``address``: ``given``
    (``--dask-security``) or Dask's configuration for ``tls://``; ``tcp://`` and the other
    unauthenticated schemes only with ``insecure`` — else one line saying why."""
    kind = scheme(address)
    if kind in SECURE_SCHEMES:
        if insecure:
            raise ValueError(f"--insecure is for an unauthenticated scheduler; {address} is "
                             f"{kind}:// (give its credentials with {FLAG})")  # fmt: skip
        if given is not None:
            return given
        from distributed import Security

        configured = Security(require_encryption=True)
        if not (configured.tls_ca_file and configured.tls_client_cert):
            raise ValueError(f"--scheduler {address}: a {kind}:// scheduler needs the client's CA, "
                             f"certificate and key: {FLAG} FILE.yaml or CA,CERT[,KEY] (or "
                             "distributed.comm.tls.ca-file and .client.cert in Dask's "
                             "configuration)")  # fmt: skip
        _check_context(configured, "Dask's configuration (distributed.comm.tls.*)")
        return ClusterSecurity(configured, "tls (Dask's configuration)")
    if given is not None:
        raise ValueError(f"{FLAG} is for a tls:// scheduler; {address} is {kind}://")
    if not insecure:
        raise ValueError(f"--scheduler {address}: a {kind}:// Dask scheduler is unauthenticated "
                         "(whoever reaches it runs code as the workers' user and forges "
                         f"results): use tls:// with {FLAG}, or --insecure")  # fmt: skip
    return ClusterSecurity(None, f"none ({kind}://, --insecure)")


# ---------------------------------------------------------------------------- helpers
def _from_config(path: Path, flag: str) -> tuple[Path, Path, Path | None]:
    import yaml

    try:
        data = yaml.safe_load(path.read_text("utf-8"))
    except OSError as exc:
        raise ValueError(f"{flag}: cannot read {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        raise ValueError(f"{where}: not a Dask configuration file (YAML): "
                         f"{getattr(exc, 'problem', None) or exc}") from None  # fmt: skip
    values = [_lookup(data, key) for key in CONFIG_KEYS]
    for key, value in zip(CONFIG_KEYS[:2], values, strict=False):
        if not isinstance(value, str) or not value:
            raise ValueError(f"{path}: {key} must name a PEM file (the client's TLS "
                             f"{'CA' if key.endswith('ca-file') else 'certificate'})")  # fmt: skip
    if values[2] is not None and not isinstance(values[2], str):
        raise ValueError(f"{path}: {CONFIG_KEYS[2]} must name a PEM file (the client's key)")
    base = path.parent
    ca, cert, key = (None if v is None else _pem(base / v, f"{path}: {k}")
                     for k, v in zip(CONFIG_KEYS, values, strict=True))  # fmt: skip
    return ca, cert, key


def _lookup(data, dotted: str):
    """``data``'s value at a dotted key; Dask's configuration treats ``-`` and ``_`` alike."""
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict):
            return None
        found = {str(k).replace("_", "-"): v for k, v in node.items()}
        node = found.get(part)
    return node


def _pem(path: Path, what: str) -> Path:
    path = path.expanduser()
    if not path.is_file():
        raise ValueError(f"{what}: no such file {path}")
    try:
        text = path.read_text("utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    if "-----BEGIN " not in text:
        raise ValueError(f"{what}: {path} is not a PEM file")
    if "PRIVATE KEY-----" in text:
        mode = stat.S_IMODE(os.stat(path).st_mode)
        if mode & 0o077:
            raise ValueError(f"{what}: {path} holds a private key and is open to group or others "
                             f"(mode {mode:04o}); chmod 600 it")  # fmt: skip
    return path


def _client_security(ca: Path, cert: Path, key: Path | None, flag: str):
    from distributed import Security

    security = Security(require_encryption=True, tls_ca_file=str(ca), tls_client_cert=str(cert),
                        tls_client_key=None if key is None else str(key),
                        tls_min_version=MIN_TLS)  # fmt: skip
    _check_context(security, flag)
    return security


def _check_context(security, what: str) -> None:
    """Load the client's credentials now: a wrong key or a bad PEM is one line, before any
    connection."""
    try:
        security.get_connection_args("client")
    except (ssl.SSLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", None) or getattr(exc, "strerror", None) or exc
        raise ValueError(f"{what}: cannot load the client's TLS credentials: {reason}") from None


__all__ = ["ClusterSecurity", "load", "scheduler_security", "scheme", "temporary"]
