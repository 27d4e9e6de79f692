"""services/kubernetes/: the YAML is well formed, and what it asks of a member is what the real CLI accepts:
every argument parses as a `leader-elect member` option (on both command-line paths), the settings build,
every $(VAR) is one the pod defines, and the ports, probes, Service name and image agree with each other
and with the package. (Not run against a cluster here: README, "Run on Kubernetes".)"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
import yaml
from test_cli_declaration import typer_values

import leader_elect
from leader_elect.cli import parse
from leader_elect.cli.commands import COMMANDS
from leader_elect.cli.member import settings_of

MANIFEST = Path(__file__).parent.parent / "services" / "kubernetes" / "leader-elect.yaml"
MEMBER = next(c for c in COMMANDS if c.words == ("member",))
#: What the pod's downward API would give (any pod of the StatefulSet).
POD = {"POD_IP": "10.1.2.3", "POD_NAME": "leader-elect-2", "POD_NAMESPACE": "default"}


def documents() -> dict[str, dict]:
    loaded = [d for d in yaml.safe_load_all(MANIFEST.read_text()) if d is not None]
    return {d["kind"]: d for d in loaded}


def container() -> dict:
    return documents()["StatefulSet"]["spec"]["template"]["spec"]["containers"][0]


def arguments() -> list[str]:
    args = [str(a) for a in container()["args"]]
    defined = {e["name"] for e in container()["env"]}
    used = {name for arg in args for name in re.findall(r"\$\((\w+)\)", arg)}
    assert used <= defined, f"$(VAR) the pod does not define: {used - defined}"
    return [re.sub(r"\$\((\w+)\)", lambda m: POD[m[1]], arg) for arg in args]


def test_the_manifest_is_a_service_a_statefulset_and_a_disruption_budget() -> None:
    assert set(documents()) == {"Service", "StatefulSet", "PodDisruptionBudget"}
    assert documents()["PodDisruptionBudget"]["spec"]["maxUnavailable"] == 1


def test_every_argument_is_a_member_option_both_paths_accept_and_the_settings_build(
        monkeypatch: pytest.MonkeyPatch) -> None:
    args = arguments()
    assert args[0] == "member"
    for name in [n for n in os.environ if n.startswith("LEADER_ELECT_")]:
        monkeypatch.delenv(name)
    monkeypatch.setenv("HOSTNAME", POD["POD_NAME"])
    options = parse.values(MEMBER, args[1:])
    assert options is not None, f"the CLI refuses {args}"
    assert options == typer_values(MEMBER, args[1:])
    settings = settings_of(options)
    assert settings.config.member_id == 3  # leader-elect-2, offset 1
    assert settings.bind == "tcp://10.1.2.3:7700" and settings.metrics_port == 9100


def test_ports_probes_dns_name_and_image_agree() -> None:
    docs, spec = documents(), container()
    service, statefulset = docs["Service"], docs["StatefulSet"]
    args = arguments()
    options = parse.values(MEMBER, args[1:])
    assert options is not None
    ports = {p["name"]: p["containerPort"] for p in spec["ports"]}
    assert options["bind"].endswith(f":{ports['peer']}") and options["metrics_port"] == ports["metrics"]
    assert {p["name"]: p["port"] for p in service["spec"]["ports"]} == ports
    assert service["spec"]["clusterIP"] == "None" and service["spec"]["publishNotReadyAddresses"] is True
    assert statefulset["spec"]["serviceName"] == service["metadata"]["name"]
    assert options["peers_dns"] == f"{service['metadata']['name']}.{POD['POD_NAMESPACE']}.svc.cluster.local"
    for probe in (spec["readinessProbe"], spec["livenessProbe"]):
        assert probe["httpGet"] == {"path": "/healthz", "port": "metrics"}
    mounts = {m["name"]: m["mountPath"] for m in spec["volumeMounts"]}
    assert str(options["log_dir"]).startswith(mounts["recordings"])
    assert options["log_max_bytes"] is not None
    assert spec["image"] == f"leader-elect:{leader_elect.__version__}"
