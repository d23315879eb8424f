"""TLS with mutual authentication and zenoh access control, on 127.0.0.1 with certificates made here.

The router config is the example of docs/zenoh.md ("A ship's network"), with only its listen
endpoint and certificate paths replaced; every session has scouting and shared memory off and
explicit tls/127.0.0.1 endpoints. The certificates come from the ``openssl`` command (the
``cryptography`` package is not a dependency); without openssl those tests are skipped.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from navfilter.adapters.zenoh.config_check import check_config, network_policy

REPO = Path(__file__).resolve().parents[1]
PREFIX = "nav/zeefakkel"
OUTPUTS = ("state", "health", "nmea/out")
NAMES = ("router", "navfilter", "sensor-gw", "bridge-display", "intruder")  # certificate common names
SETTLE_S = 0.5  # after the last put the test waits this long for samples the ACL should have stopped

needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None,
                                   reason="no openssl command to make the test CA and certificates")


def _openssl(cwd: Path, *args: str) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_pki(directory: Path, names=NAMES) -> Path:
    """A CA (``ca.pem``) and, per name, ``<name>.pem`` / ``<name>-key.pem`` (PKCS#8) signed by it:
    CN = name, subjectAltName 127.0.0.1 and localhost, usable as TLS server and client."""
    directory.mkdir(parents=True, exist_ok=True)
    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")
    _openssl(directory, "req", "-x509", *ec, "-keyout", "ca-key.pem", "-out", "ca.pem", "-days", "2",
             "-subj", "/CN=navfilter test CA", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    for name in names:
        (directory / f"{name}.ext").write_text(
            "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n"
            "extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=IP:127.0.0.1,DNS:localhost\n")
        _openssl(directory, "req", *ec, "-keyout", f"{name}-raw.pem", "-out", f"{name}.csr", "-subj", f"/CN={name}")
        _openssl(directory, "pkcs8", "-topk8", "-nocrypt", "-in", f"{name}-raw.pem", "-out", f"{name}-key.pem")
        _openssl(directory, "x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem",
                 "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext")
    return directory


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    return make_pki(tmp_path_factory.mktemp("pki"))


@pytest.fixture(scope="module")
def rogue_pki(tmp_path_factory):
    """Another CA's certificate that claims to be the daemon."""
    return make_pki(tmp_path_factory.mktemp("rogue"), names=("navfilter",))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def docs_router_example() -> str:
    """The JSON5 block of docs/zenoh.md that follows the ``router-acl-example`` marker."""
    text = (REPO / "docs" / "zenoh.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- router-acl-example:.*?-->\s*```json5\n(.*?)```", text, re.S)
    assert match, "docs/zenoh.md lost its router ACL example"
    return match[1]


def _insert(config: zenoh.Config, key: str, value) -> None:
    config.insert_json5(key, json.dumps(value))


def router_config(pki: Path, port: int, acl: bool = True) -> zenoh.Config:
    config = zenoh.Config.from_json5(docs_router_example())
    _insert(config, "listen/endpoints", [f"tls/127.0.0.1:{port}"])
    for key, file in (("root_ca_certificate", "ca.pem"), ("listen_certificate", "router.pem"),
                      ("listen_private_key", "router-key.pem")):
        _insert(config, f"transport/link/tls/{key}", str(pki / file))
    _insert(config, "access_control/enabled", acl)
    return config


def client_config(port: int, ca: Path, cert_dir: Path | None, name: str | None) -> dict:
    tls = {"root_ca_certificate": str(ca / "ca.pem"), "verify_name_on_connect": True}
    if name is not None:
        tls |= {"enable_mtls": True, "connect_certificate": str(cert_dir / f"{name}.pem"),
                "connect_private_key": str(cert_dir / f"{name}-key.pem")}
    return {"mode": "client", "listen": {"endpoints": []},
            "connect": {"endpoints": [f"tls/127.0.0.1:{port}"], "timeout_ms": 1000},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"shared_memory": {"enabled": False}, "link": {"tls": tls}}}


def _open(config: dict | zenoh.Config) -> zenoh.Session:
    assert check_config(config) == []  # tls/127.0.0.1, no scouting, no SHM: loopback policy holds
    return zenoh.open(config if isinstance(config, zenoh.Config) else zenoh.Config.from_json5(json.dumps(config)))


def test_the_docs_example_is_valid_zenoh_config_and_needs_allow_network():
    config = zenoh.Config.from_json5(docs_router_example())
    refused, warnings = network_policy(config, allow_network=False)
    assert len(refused) == 1 and refused[0].startswith("listen/endpoints: endpoint 'tls/192.168.10.5:7447'")
    assert network_policy(config, allow_network=True) == ([], refused)
    assert json.loads(config.get_json("access_control/default_permission")) == "deny"
    assert json.loads(config.get_json("transport/link/tls/enable_mtls")) is True
    cns = {cn for s in json.loads(config.get_json("access_control/subjects")) for cn in s["cert_common_names"]}
    assert cns == {"navfilter", "sensor-gw", "bridge-display"}


def _deliveries(pki: Path, acl: bool) -> set[tuple[str, str]]:
    """(key under the prefix, publisher) of every sample the display received, after each node put
    every output and an input, the router (the daemon in navfilter's own topology) last."""
    port = _free_port()
    received, lock = set(), threading.Lock()
    done = threading.Event()

    def on_sample(sample):
        with lock:
            received.add((str(sample.key_expr)[len(PREFIX) + 1:], sample.payload.to_string()))
            if sample.payload.to_string() == "end":
                done.set()

    with _open(router_config(pki, port, acl)) as router:
        clients = {name: _open(client_config(port, pki, pki, name))
                   for name in ("bridge-display", "navfilter", "sensor-gw", "intruder")}
        try:
            sub = clients["bridge-display"].declare_subscriber(f"{PREFIX}/**", on_sample)
            publishers = {name: clients[name] for name in ("navfilter", "sensor-gw", "intruder")}
            deadline = time.monotonic() + 10.0  # until the daemon's first put is through: routes are in place
            while not any(who == "navfilter" for _, who in received) and time.monotonic() < deadline:
                publishers["navfilter"].put(f"{PREFIX}/health", "navfilter")
                time.sleep(0.05)
            for name, session in publishers.items():
                for key in (*OUTPUTS, "nmea/gps1", "json/gps1"):
                    session.put(f"{PREFIX}/{key}", name)
            router.put(f"{PREFIX}/state", "router")
            clients["navfilter"].put(f"{PREFIX}/health", "end")
            assert done.wait(10.0), f"the daemon's last put never arrived; got {sorted(received)}"
            time.sleep(SETTLE_S)
            sub.undeclare()
        finally:
            for session in clients.values():
                session.close()
    with lock:
        return set(received) - {("health", "end")}


@needs_openssl
def test_tls_pub_sub_and_the_acl_lets_only_the_daemon_publish_outputs(pki):
    got = _deliveries(pki, acl=True)
    for key in OUTPUTS:
        assert (key, "navfilter") in got
        assert (key, "sensor-gw") not in got, f"a gateway's put on {key} was delivered"
        assert (key, "intruder") not in got, f"an unknown certificate's put on {key} was delivered"
    assert ("state", "router") in got  # the daemon as the router: its own outputs reach the display
    assert ("nmea/gps1", "sensor-gw") in got and ("json/gps1", "sensor-gw") in got  # gateways put inputs
    assert not {k for k, who in got if who == "intruder"}  # matching no subject: nothing at all
    assert ("nmea/gps1", "navfilter") not in got  # the daemon publishes outputs only


@needs_openssl
def test_without_access_control_the_same_puts_are_all_delivered(pki):
    """The control: the denials above are the ACL's, not the setup's."""
    got = _deliveries(pki, acl=False)
    for name in ("navfilter", "sensor-gw", "intruder"):
        for key in (*OUTPUTS, "nmea/gps1"):
            assert (key, name) in got


@needs_openssl
@pytest.mark.parametrize("who", ["other CA, CN navfilter", "no client certificate"])
def test_a_node_without_a_certificate_of_the_ship_ca_cannot_connect(pki, rogue_pki, who):
    port = _free_port()
    with _open(router_config(pki, port)):
        config = (client_config(port, pki, rogue_pki, "navfilter") if who.startswith("other")
                  else client_config(port, pki, None, None))
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(zenoh.Config.from_json5(json.dumps(config)))


# ---- `navfilter run` and [zenoh] allow_network (loopback only: the exposure is a writable adminspace) ----

def test_navfilter_run_takes_a_network_config_only_when_the_operator_allows_it(tmp_path):
    import io

    from navfilter.adapters.zenoh.session import loopback_config
    from navfilter.service import serve
    from navfilter.service_config import ConfigError, load_service_config
    from navfilter.service_messages import JsonLog

    exposed = loopback_config("router", listen_port=_free_port())
    exposed["adminspace"] = {"enabled": True, "permissions": {"read": True, "write": True}}
    (tmp_path / "exposed.json5").write_text(json.dumps(exposed))
    head = '[vessel]\nname = "v"\n[zenoh]\nconfig = "exposed.json5"\n'
    for extra, message in (("", "adminspace/permissions/write"), ('allow_network = "yes"\n', "[zenoh] allow_network")):
        (tmp_path / "navfilter.toml").write_text(head + extra)
        with pytest.raises(ConfigError, match=re.escape(message)):
            load_service_config(tmp_path / "navfilter.toml")
    (tmp_path / "navfilter.toml").write_text(head + "allow_network = true\n")
    config = load_service_config(tmp_path / "navfilter.toml")
    stream, stop, ready = io.StringIO(), threading.Event(), threading.Event()
    thread = threading.Thread(target=serve, args=(config, stop, ready.set, JsonLog(stream)))
    thread.start()
    try:
        assert ready.wait(10.0)
    finally:
        stop.set()
        thread.join(10.0)
    events = [json.loads(line) for line in stream.getvalue().splitlines()]
    warnings = [e for e in events if e["event"] == "network_exposure"]
    assert len(warnings) == 1 and warnings[0]["level"] == "warning"
    assert warnings[0]["exposure"].startswith("adminspace/permissions/write")
    assert [e["event"] for e in events].index("network_exposure") < [e["event"] for e in events].index("ready")
