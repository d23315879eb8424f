"""Network policy of zenoh configurations: loopback only by default, a network only when allowed.

After zenoh itself has parsed a config (zenoh 1.x JSON5 config, unknown keys rejected), every
finding is one string that starts with the offending key, in one of two classes:

* **problems**, refused whatever the operator says: zenoh rejects the config or it cannot be read,
  or ``transport/shared_memory/enabled`` is not explicitly ``false`` (the 1.10 default creates
  files in /dev/shm that a killed process leaves behind);
* **network exposures**, what lets traffic leave 127.0.0.1 / [::1] or lets another party open it:

  - ``scouting/multicast/enabled`` not explicitly ``false`` (zenoh's default ``true`` sends UDP
    to 224.0.0.224:7446 on every interface);
  - ``scouting/gossip/enabled`` not explicitly ``false`` (gossip makes a node connect to locators
    other nodes advertise);
  - an endpoint of ``listen/endpoints`` or ``connect/endpoints`` (a list, or a per-mode mapping)
    other than ``tcp/127.0.0.1:<port>``, ``tcp/[::1]:<port>``, ``tcp/localhost:<port>`` or
    ``tls/127.0.0.1:<port>`` without ``?metadata`` or ``#config``; port 0 (any free port) for
    listening only. An unset ``listen/endpoints`` is one: zenoh then listens on ``tcp/[::]:0``
    (peer) or ``tcp/[::]:7447`` (router), every interface;
  - ``adminspace`` enabled with ``permissions/write``: any session that reaches this one may
    rewrite its configuration at run time (add a listener on 0.0.0.0, load a plugin);
  - ``plugins_loading/enabled``: plugin libraries are loaded from the search directories, and a
    plugin may listen anywhere;
  - a plugin under ``plugins``: the REST plugin unless its ``http_port`` is bound to
    127.0.0.1, localhost or [::1] (a bare port listens on every interface); any other plugin,
    whose sockets this check cannot see.

The loopback policy (:func:`check_config`, what the repository's files, the tests and CI keep)
refuses both classes. :func:`network_policy` with ``allow_network=True`` (``[zenoh]
allow_network = true`` in navfilter.toml, off by default) refuses the problems only and returns
the exposures as warnings, to be logged at start.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import zenoh

_LOOPBACK_ENDPOINT = re.compile(r"(?:tcp/(?:127\.0\.0\.1|\[::1\]|localhost)|tls/127\.0\.0\.1):([0-9]{1,5})",
                                re.ASCII)
_LOOPBACK_HTTP = re.compile(r"(?:127\.0\.0\.1|localhost|\[::1\]):([0-9]{1,5})", re.ASCII)
_MUST_BE_FALSE = {  # key: (why, is it a network exposure?)
    "scouting/multicast/enabled": ("multicast scouting sends UDP to 224.0.0.224:7446 on every interface", True),
    "scouting/gossip/enabled": ("gossip scouting connects to locators that other nodes advertise", True),
    "transport/shared_memory/enabled": ("shared memory leaves files in /dev/shm after a kill", False),
}


def _as_zenoh_config(obj_or_path: Any) -> zenoh.Config:
    if isinstance(obj_or_path, zenoh.Config):
        return obj_or_path
    if isinstance(obj_or_path, dict):
        return zenoh.Config.from_json5(json.dumps(obj_or_path))
    if isinstance(obj_or_path, (str, Path)):
        return zenoh.Config.from_json5(Path(obj_or_path).read_text(encoding="utf-8"))
    raise TypeError(f"expected a zenoh.Config, a dict or a path, got {type(obj_or_path).__name__}")


def _get(config: zenoh.Config, key: str) -> Any:
    return json.loads(config.get_json(key))


def _endpoint_exposures(key: str, endpoints: Any, listening: bool) -> list[str]:
    if isinstance(endpoints, dict):
        listed = [(f"{key}/{mode}", ep) for mode, eps in endpoints.items() for ep in (eps or [])]
    else:
        listed = [(key, ep) for ep in endpoints]
    found = []
    for where, endpoint in listed:
        match = _LOOPBACK_ENDPOINT.fullmatch(str(endpoint))
        port = None if match is None else int(match[1])
        if port is None or port > 65535 or (port == 0 and not listening):
            plain = " (plain TCP: neither encrypted nor authenticated)" if str(endpoint).startswith("tcp/") else ""
            found.append(f"{where}: endpoint {endpoint!r} is not loopback{plain} "
                         f"(tcp/127.0.0.1:<port>, tcp/[::1]:<port>, tcp/localhost:<port>, tls/127.0.0.1:<port>)")
    return found


def _plugin_exposures(config: zenoh.Config) -> list[str]:
    found = []
    if _get(config, "plugins_loading/enabled") is True:
        found.append("plugins_loading/enabled: true loads plugin libraries from "
                     f"{_get(config, 'plugins_loading/search_dirs')}; a plugin may listen on any interface")
    for name, settings in (_get(config, "plugins") or {}).items():
        if name == "rest" and isinstance(settings, dict):
            port = str(settings.get("http_port", ""))
            match = _LOOPBACK_HTTP.fullmatch(port)
            if match is None or not 0 < int(match[1]) < 65536:
                found.append(f"plugins/rest/http_port: {settings.get('http_port')!r} is not bound to loopback "
                             "(127.0.0.1:<port>, localhost:<port>, [::1]:<port>); a bare port is every interface")
        else:
            found.append(f"plugins/{name}: a plugin whose sockets this check cannot see")
    return found


def _findings(obj_or_path: Any) -> tuple[list[str], list[str]]:
    """(problems, network exposures) of a config (module docstring)."""
    try:
        config = _as_zenoh_config(obj_or_path)
    except zenoh.ZError as err:
        return [f"<config>: zenoh rejects it: {err}"], []
    except (OSError, UnicodeDecodeError) as err:
        return [f"<config>: cannot be read: {err}"], []
    problems, exposures = [], []
    for key, (why, network) in _MUST_BE_FALSE.items():
        value = _get(config, key)
        if value is not False:
            (exposures if network else problems).append(
                f"{key}: must be explicitly false, is {json.dumps(value)} ({why})")
    for key, listening in (("listen/endpoints", True), ("connect/endpoints", False)):
        exposures.extend(_endpoint_exposures(key, _get(config, key), listening))
    if _get(config, "adminspace/enabled") is True and _get(config, "adminspace/permissions/write") is True:
        exposures.append("adminspace/permissions/write: true with adminspace enabled: any session that reaches "
                         "this one may rewrite its configuration (add a listener, load a plugin)")
    exposures.extend(_plugin_exposures(config))
    return problems, exposures


def check_config(obj_or_path: Any) -> list[str]:
    """Loopback policy findings of a zenoh config (module docstring); an empty list when it passes.

    ``obj_or_path`` is a zenoh.Config, a dict (as for ``zenoh.Config.from_json5``) or the path of
    a JSON5 file. A config zenoh itself rejects is reported as one problem, never raised."""
    problems, exposures = _findings(obj_or_path)
    return problems + exposures


def network_policy(obj_or_path: Any, allow_network: bool = False) -> tuple[list[str], list[str]]:
    """``(refused, warnings)`` of a zenoh config under the operator's ``allow_network`` switch.

    Loopback only (``allow_network=False``, the default): everything :func:`check_config` finds is
    refused and there are no warnings. With ``allow_network=True`` only the problems are refused and
    the network exposures (non-loopback endpoints, scouting, a writable adminspace, plugins) come
    back as warnings, one per exposure, each naming its key and endpoint."""
    if not isinstance(allow_network, bool):
        raise TypeError(f"allow_network must be a bool, got {allow_network!r}")
    problems, exposures = _findings(obj_or_path)
    return (problems, exposures) if allow_network else (problems + exposures, [])
