"""Opening zenoh sessions only with configs that pass the network policy (config_check).

``loopback_config`` builds the config dict every navfilter tool and test uses; ``load_config``
reads a JSON5 file (zenoh 1.x config format); both are checked before zenoh sees them: loopback
only, unless the caller passes the operator's ``allow_network`` (then the exposures are warnings).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import zenoh

from navfilter.adapters.zenoh.config_check import network_policy

MODES = ("peer", "client", "router")


def loopback_config(mode: str, listen_port: int | None = None, connect_port: int | None = None) -> dict:
    """Zenoh 1.x config dict: ``mode``, explicit tcp/127.0.0.1 endpoints, no scouting, no SHM.

    No listen port means listening on nothing, no connect port means connecting to nothing."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    endpoints = {}
    for name, port in (("listen", listen_port), ("connect", connect_port)):
        if port is not None and not (isinstance(port, int) and 0 < port < 65536):
            raise ValueError(f"{name}_port must be an int in 1..65535, got {port!r}")
        endpoints[name] = {"endpoints": [] if port is None else [f"tcp/127.0.0.1:{port}"]}
    return {
        "mode": mode,
        **endpoints,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"shared_memory": {"enabled": False}},
    }


def _checked(config: Path | dict | zenoh.Config, origin: str, allow_network: bool,
             on_warning: Callable[[str], None] | None) -> None:
    refused, warnings = network_policy(config, allow_network)
    if refused:
        policy = "the loopback policy" if not allow_network else "the network policy"
        raise ValueError(f"{origin}: zenoh config breaks {policy}: " + "; ".join(refused))
    for warning in warnings:
        if on_warning is not None:
            on_warning(warning)


def load_config(path: str | Path, allow_network: bool = False,
                on_warning: Callable[[str], None] | None = None) -> zenoh.Config:
    """A zenoh JSON5 config file (zenoh 1.x format) as zenoh.Config, checked by config_check.

    ValueError naming the offending keys when zenoh rejects the file or it breaks the loopback
    policy; with ``allow_network`` its network exposures are allowed and each goes to
    ``on_warning`` (config_check.network_policy)."""
    _checked(Path(path), str(path), allow_network, on_warning)
    return zenoh.Config.from_json5(Path(path).read_text(encoding="utf-8"))


def open_session(path_or_config: str | Path | dict | zenoh.Config, allow_network: bool = False,
                 on_warning: Callable[[str], None] | None = None) -> zenoh.Session:
    """``zenoh.open`` of a checked config: a JSON5 path, a config dict or a zenoh.Config.

    Loopback only unless ``allow_network`` (the operator's ``[zenoh] allow_network``); then each
    network exposure is passed to ``on_warning`` before the session opens."""
    if isinstance(path_or_config, (str, Path)):
        return zenoh.open(load_config(path_or_config, allow_network, on_warning))
    if isinstance(path_or_config, dict):
        _checked(path_or_config, "config", allow_network, on_warning)
        return zenoh.open(zenoh.Config.from_json5(json.dumps(path_or_config)))
    if isinstance(path_or_config, zenoh.Config):
        _checked(path_or_config, "config", allow_network, on_warning)
        return zenoh.open(path_or_config)
    raise TypeError(f"expected a path, a dict or a zenoh.Config, got {type(path_or_config).__name__}")
