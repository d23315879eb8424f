"""The loopback policy: every zenoh config in the repository and in the tests keeps traffic on 127.0.0.1."""

import itertools
import json
import re
from pathlib import Path

import pytest
import zenoh

from navfilter.adapters.zenoh.config_check import check_config, network_policy
from navfilter.adapters.zenoh.session import MODES, load_config, loopback_config, open_session

REPO = Path(__file__).resolve().parents[1]


def _repo_json5_files() -> list[Path]:
    skip = {".git", ".venv", "node_modules", "__pycache__"}
    return sorted(p for p in REPO.rglob("*.json5") if not skip & set(p.relative_to(REPO).parts))


JSON5_FILES = _repo_json5_files()


def test_the_shipped_configs_are_found():
    names = {p.relative_to(REPO).as_posix() for p in JSON5_FILES}
    assert {"config/zenoh.json5", "config/zenoh-client.json5"} <= names


@pytest.mark.parametrize("path", JSON5_FILES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_json5_file_in_the_repo_passes_and_loads(path):
    assert check_config(path) == []
    config = load_config(path)
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("transport/shared_memory/enabled")) is False


@pytest.mark.parametrize("mode,listen_port,connect_port",
                         list(itertools.product(MODES, (None, 7447, 65535), (None, 1, 17447))))
def test_every_config_the_tests_build_passes(mode, listen_port, connect_port):
    config = loopback_config(mode, listen_port, connect_port)
    assert check_config(config) == []
    assert config["listen"]["endpoints"] == ([] if listen_port is None else [f"tcp/127.0.0.1:{listen_port}"])
    assert config["connect"]["endpoints"] == ([] if connect_port is None else [f"tcp/127.0.0.1:{connect_port}"])


def _with(config: dict, key: str, value) -> dict:
    """A deep copy of config with ``key`` ('a/b/c') set to value."""
    config = json.loads(json.dumps(config))
    *path, last = key.split("/")
    node = config
    for part in path:
        node = node.setdefault(part, {})
    node[last] = value
    return config


BASE = loopback_config("peer", listen_port=7447, connect_port=7448)


@pytest.mark.parametrize("key,value", [
    ("scouting/multicast/enabled", True),
    ("scouting/gossip/enabled", True),
    ("transport/shared_memory/enabled", True),
])
def test_a_scouting_or_shm_switch_left_on_is_rejected_by_name(key, value):
    problems = check_config(_with(BASE, key, value))
    assert len(problems) == 1 and problems[0].startswith(key + ":")


@pytest.mark.parametrize("key", ["scouting/multicast/enabled", "scouting/gossip/enabled",
                                 "transport/shared_memory/enabled"])
def test_a_switch_not_set_explicitly_is_rejected(key):
    config = json.loads(json.dumps(BASE))
    *path, last = key.split("/")
    node = config
    for part in path:
        node = node[part]
    del node[last]
    problems = check_config(config)
    assert len(problems) == 1 and problems[0].startswith(key + ":")


@pytest.mark.parametrize("key,endpoints", [
    ("listen/endpoints", ["tcp/0.0.0.0:7447"]),
    ("listen/endpoints", ["tcp/[::]:7447"]),
    ("connect/endpoints", ["tcp/192.168.1.20:7447"]),
    ("connect/endpoints", ["tcp/10.0.0.5:7447"]),
    ("connect/endpoints", ["tcp/127.0.0.1:7447", "tcp/192.168.0.1:7447"]),
    ("connect/endpoints", ["udp/127.0.0.1:7447"]),
    ("connect/endpoints", ["tcp/127.0.0.1:0"]),
    ("connect/endpoints", ["tls/localhost:7447"]),
    ("connect/endpoints", ["quic/127.0.0.1:7447"]),
    ("listen/endpoints", ["tcp/127.0.0.1:7447#iface=eth0"]),
    ("listen/endpoints", ["tcp/127.0.0.1:70000"]),
    ("listen/endpoints", {"peer": ["tcp/127.0.0.1:7447"], "router": ["tcp/0.0.0.0:7447"]}),
])
def test_a_non_loopback_endpoint_is_rejected(key, endpoints):
    problems = check_config(_with(BASE, key, endpoints))
    assert problems and all(p.startswith(key) for p in problems)


@pytest.mark.parametrize("endpoint", ["tcp/[::1]:7447", "tcp/localhost:7447", "tls/127.0.0.1:7447"])
def test_loopback_spellings_and_loopback_tls_are_accepted(endpoint):
    assert check_config(_with(BASE, "connect/endpoints", [endpoint])) == []


def test_an_unset_listen_falls_back_to_every_interface_and_is_rejected():
    config = json.loads(json.dumps(BASE))
    del config["listen"]
    problems = check_config(config)
    assert problems and all(p.startswith("listen/endpoints") and "[::]" in p for p in problems)


def test_the_default_zenoh_config_breaks_every_rule():
    problems = check_config(zenoh.Config())
    for key in ("scouting/multicast/enabled", "scouting/gossip/enabled", "transport/shared_memory/enabled",
                "listen/endpoints"):
        assert any(p.startswith(key) for p in problems), key


def test_a_config_zenoh_rejects_is_one_problem_not_an_exception():
    problems = check_config(_with(BASE, "scouting/multicast/enabld", False))
    assert len(problems) == 1 and "enabld" in problems[0]


def test_load_config_raises_naming_the_key(tmp_path):
    path = tmp_path / "bad.json5"
    path.write_text(Path(REPO / "config/zenoh.json5").read_text().replace(
        'listen: { endpoints: ["tcp/127.0.0.1:7447"] }', 'listen: { endpoints: ["tcp/0.0.0.0:7447"] }'))
    with pytest.raises(ValueError, match=r"listen/endpoints: endpoint 'tcp/0\.0\.0\.0:7447'"):
        load_config(path)


def test_open_session_refuses_a_bad_config_before_opening():
    with pytest.raises(ValueError, match="scouting/multicast/enabled"):
        open_session(_with(BASE, "scouting/multicast/enabled", True))
    with pytest.raises(ValueError, match="connect/endpoints"):
        open_session(zenoh.Config.from_json5(json.dumps(_with(BASE, "connect/endpoints", ["tcp/192.168.3.3:1"]))))


def _commented_blocks(text: str) -> list[str]:
    """The JSON5 objects written inside // comments of a config (``key: { ... }`` at any indent)."""
    lines = [line.strip()[2:] for line in text.splitlines() if line.strip().startswith("//")]
    blocks, depth, current = [], 0, []
    for line in lines:
        if not current and not re.match(r"\s*[a-z_]+: \{", line):
            continue
        current.append(line)
        depth += line.count("{") - line.count("}")
        if depth == 0:
            blocks.append("{" + "\n".join(current).rstrip().rstrip(",") + "}")
            current = []
    return blocks


def test_the_tls_and_acl_examples_in_the_client_config_are_valid_zenoh_config():
    blocks = {re.match(r"\{\s*([a-z_]+):", block)[1]: block
              for block in _commented_blocks((REPO / "config/zenoh-client.json5").read_text())}
    assert set(blocks) == {"connect", "transport", "access_control"}
    parsed = {key: zenoh.Config.from_json5(block) for key, block in blocks.items()}
    assert json.loads(parsed["connect"].get_json("connect/endpoints"))[0].startswith("tls/")
    assert json.loads(parsed["transport"].get_json("transport/link/tls/enable_mtls")) is True
    assert json.loads(parsed["access_control"].get_json("access_control/default_permission")) == "deny"


# ---- The network policy: adminspace, plugins, and the operator's allow_network -------------------

@pytest.mark.parametrize("key,value", [
    ("adminspace", {"enabled": True, "permissions": {"read": True, "write": True}}),
    ("plugins_loading", {"enabled": True}),
    ("plugins", {"rest": {"http_port": 8000}}),
    ("plugins", {"rest": {"http_port": "8000"}}),
    ("plugins", {"rest": {"http_port": "0.0.0.0:8000"}}),
    ("plugins", {"rest": {"http_port": "192.168.1.2:8000"}}),
    ("plugins", {"storage_manager": {"volumes": {}}}),
])
def test_a_writable_adminspace_or_a_plugin_that_may_listen_is_a_network_exposure(key, value):
    problems = check_config(_with(BASE, key, value))
    assert len(problems) == 1 and problems[0].startswith(key)
    refused, warnings = network_policy(_with(BASE, key, value), allow_network=True)
    assert refused == [] and warnings == problems


@pytest.mark.parametrize("key,value", [
    ("adminspace", {"enabled": True, "permissions": {"read": True, "write": False}}),
    ("adminspace", {"enabled": False, "permissions": {"read": True, "write": True}}),
    ("plugins", {"rest": {"http_port": "127.0.0.1:8000"}}),
    ("plugins", {"rest": {"http_port": "localhost:8000"}}),
    ("plugins", {"rest": {"http_port": "[::1]:8000"}}),
])
def test_a_read_only_adminspace_and_a_loopback_rest_plugin_pass(key, value):
    assert check_config(_with(BASE, key, value)) == []


LAN = _with(_with(_with(BASE, "listen/endpoints", ["tls/192.168.10.5:7447"]),
                  "connect/endpoints", ["tcp/10.0.0.7:7447", "tcp/127.0.0.1:7448"]),
            "scouting/multicast/enabled", True)


def test_loopback_only_is_the_default_and_refuses_every_exposure():
    refused, warnings = network_policy(LAN)
    assert warnings == [] and refused == check_config(LAN)
    assert [p.split(":")[0] for p in refused] == ["scouting/multicast/enabled", "listen/endpoints", "connect/endpoints"]


def test_allow_network_turns_the_exposures_into_warnings_naming_each_endpoint():
    refused, warnings = network_policy(LAN, allow_network=True)
    assert refused == []
    assert len(warnings) == 3
    assert any("'tls/192.168.10.5:7447'" in w for w in warnings)
    assert any("'tcp/10.0.0.7:7447'" in w and "plain TCP" in w for w in warnings)
    assert not any("127.0.0.1:7448" in w for w in warnings)


def test_allow_network_never_allows_shared_memory_or_a_config_zenoh_rejects():
    refused, warnings = network_policy(_with(LAN, "transport/shared_memory/enabled", True), allow_network=True)
    assert [p.split(":")[0] for p in refused] == ["transport/shared_memory/enabled"] and len(warnings) == 3
    refused, warnings = network_policy(_with(LAN, "scouting/gossip/enabld", False), allow_network=True)
    assert len(refused) == 1 and "enabld" in refused[0] and warnings == []


def test_allow_network_must_be_a_bool():
    with pytest.raises(TypeError, match="allow_network"):
        network_policy(BASE, allow_network="yes")


def test_load_config_with_allow_network_passes_each_warning_on(tmp_path):
    path = tmp_path / "lan.json5"
    path.write_text(json.dumps(LAN))
    with pytest.raises(ValueError, match="loopback policy.*listen/endpoints"):
        load_config(path)
    seen = []
    config = load_config(path, allow_network=True, on_warning=seen.append)
    assert json.loads(config.get_json("listen/endpoints")) == ["tls/192.168.10.5:7447"]
    assert seen == network_policy(LAN, allow_network=True)[1]
