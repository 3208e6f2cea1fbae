"""How a process joins the zenoh bus, as plain data (no zenoh here: ``cosim.bus`` opens it).

One record for the scenario's ``[bus]`` table, the ``COSIM_ZENOH_*`` environment and the
command-line flags of ``cosim watch``. ``origins`` remembers where each field came from (a
``file:line`` of the scenario or the environment variable), so that an endpoint the network
refuses is reported with the place it was written.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

MODES = ("peer", "client", "router")
#: default publish decimation of the signals, in macro steps
PUBLISH_EVERY = 10
#: default number of samples per signal the master keeps for late subscribers (the whole of
#: the shipped missions at their decimation; about 0.3 kB each in zenoh's cache)
HISTORY = 2000

ENV_MODE = "COSIM_ZENOH_MODE"
ENV_CONNECT = "COSIM_ZENOH_CONNECT"
ENV_LISTEN = "COSIM_ZENOH_LISTEN"
ENV_LOWLATENCY = "COSIM_ZENOH_LOWLATENCY"
#: a zenoh JSON5 configuration file (``cosim.bus`` loads it with zenoh's own loader)
ENV_CONFIG = "COSIM_ZENOH_CONFIG"


def split_endpoints(text: str) -> tuple[str, ...]:
    """``"tcp/a:1, tcp/b:2"`` -> ``("tcp/a:1", "tcp/b:2")``."""
    return tuple(e.strip() for e in text.split(",") if e.strip())


@dataclass(frozen=True)
class BusConfig:
    """zenoh settings of one process.

    ``connect``/``listen`` are zenoh endpoints (``tcp/host:port``); empty in peer mode means the
    loopback default of ``cosim.bus``. ``publish_every``: the master publishes its signals every
    N macro steps (0 = never). ``multicast_scouting`` is off (no traffic leaves the machine
    unless endpoints say so). ``low_latency``: zenoh's low-latency unicast transport (no
    batching, no QoS); every peer must agree. ``history``: samples per signal the master keeps
    for subscribers that join late (0 = none). ``config``: a zenoh JSON5 configuration file
    (TLS, access control, anything zenoh reads), merged with these settings by ``cosim.bus``:
    the fields set here explicitly (``origins``) override the file, the file overrides the
    defaults; empty = none.
    """

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    publish_every: int = PUBLISH_EVERY
    history: int = HISTORY
    multicast_scouting: bool = False
    low_latency: bool = False
    config: str = ""
    #: field name -> where its value was written (``"quad.toml:14"``, ``"COSIM_ZENOH_LISTEN"``)
    origins: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"bus mode must be one of {MODES}, got {self.mode!r}")
        object.__setattr__(self, "connect", tuple(self.connect))
        object.__setattr__(self, "listen", tuple(self.listen))
        for e in (*self.connect, *self.listen):
            if not isinstance(e, str) or "/" not in e:
                raise ValueError(f"zenoh endpoint must look like 'tcp/host:port', got {e!r}")
        if not isinstance(self.config, str):
            raise ValueError(f"bus config must be a file name (a string), got {self.config!r}")
        for name in ("publish_every", "history"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0 (0 = off), got {v!r}")

    def origin(self, name: str) -> str:
        """Where field ``name`` was set (``"the bus configuration"`` when not recorded)."""
        return self.origins.get(name, "the bus configuration")

    def with_env(self, environ: Mapping[str, str] | None = None) -> BusConfig:
        """This configuration with the ``COSIM_ZENOH_*`` overrides applied."""
        env = os.environ if environ is None else environ
        changes: dict = {}
        origins = dict(self.origins)
        if env.get(ENV_MODE):
            changes["mode"] = env[ENV_MODE].strip()
            origins["mode"] = ENV_MODE
        for name, var in (("connect", ENV_CONNECT), ("listen", ENV_LISTEN)):
            if var in env:
                changes[name] = split_endpoints(env[var])
                origins[name] = var
        # a --zenoh-config flag wins over the environment (which a spawning parent sets)
        if env.get(ENV_CONFIG, "").strip() and not self.origin("config").startswith("--"):
            changes["config"] = env[ENV_CONFIG].strip()
            origins["config"] = ENV_CONFIG
        if env.get(ENV_LOWLATENCY):
            value = env[ENV_LOWLATENCY].strip().lower()
            changes["low_latency"] = value in ("1", "true", "yes", "on")
            origins["low_latency"] = ENV_LOWLATENCY
        if not changes:
            return self
        if "mode" in changes and changes["mode"] not in MODES:
            raise ValueError(f"{ENV_MODE} must be one of {MODES}, got {changes['mode']!r}")
        return replace(self, origins=origins, **changes)

    @classmethod
    def from_env(
        cls, base: BusConfig | None = None, environ: Mapping[str, str] | None = None
    ) -> BusConfig:
        """``base`` (default: ``BusConfig()``) with the ``COSIM_ZENOH_*`` overrides applied."""
        return (base or cls()).with_env(environ)

    def to_env(self) -> dict[str, str]:
        """The ``COSIM_ZENOH_*`` variables that reproduce this configuration in a child."""
        return {
            ENV_MODE: self.mode,
            ENV_CONNECT: ",".join(self.connect),
            ENV_LISTEN: ",".join(self.listen),
            ENV_LOWLATENCY: "1" if self.low_latency else "0",
            ENV_CONFIG: self.config,
        }

    def with_config_file(self, path: str | None, origin: str) -> BusConfig:
        """This configuration with the zenoh config file ``path`` (a command-line flag:
        ``origin`` names it); unchanged when ``path`` is empty."""
        if not path:
            return self
        return replace(self, config=str(path), origins={**self.origins, "config": origin})


def add_config_argument(p) -> None:
    """``--zenoh-config FILE`` of every command that opens a session (an argparse parser)."""
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help=f"zenoh's own JSON5 config (TLS, access control; default: env {ENV_CONFIG}), e.g. "
        "one written by `cosim bus certs` (docs/multihost.md)",
    )
