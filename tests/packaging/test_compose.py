"""``compose.yaml``: what each process of the deployment gets is a configuration the service
accepts. No Docker engine runs on the development machines, so the file is read here: every
ocqs service's environment (with the keys the operator would give) makes ``Settings`` that
``ocqs serve`` would start with, the replicas share one Redis, the viewer follows it and is
reachable only through the proxy, and the proxy's template checks the key.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from server import Settings
from server.services.auth import exposure_problems

ROOT = Path(__file__).resolve().parents[2]
GIVEN = {"OCQS_API_KEYS": "key-one,key-two", "OCQS_VIEWER_KEY": "key-one"}


def interpolate(value: str) -> str:
    """Compose's ``${VAR}``, ``${VAR:-default}`` and ``${VAR:?message}`` with ``GIVEN``."""
    def one(m: re.Match) -> str:
        name, op, rest = m.group(1), m.group(2), m.group(3)
        if name in GIVEN:
            return GIVEN[name]
        assert op == ":-", f"${{{name}}} has no default and is not given"
        return rest

    return re.sub(r"\$\{(\w+)(?:(:[-?])([^}]*))?\}", one, value)


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "compose.yaml").read_text())


def settings_of(service: dict) -> Settings:
    env = {k: interpolate(str(v)) for k, v in service["environment"].items()}
    return Settings(**{k.removeprefix("OCQS_").lower(): v for k, v in env.items()})


def ocqs_services(compose: dict) -> dict[str, dict]:
    return {name: s for name, s in compose["services"].items() if s.get("build") == "."}


def test_two_api_replicas_and_one_viewer_share_one_redis(compose):
    services = ocqs_services(compose)
    assert sorted(services) == ["api-1", "api-2", "viewer"]
    assert "redis" in compose["services"]
    urls = {settings_of(s).store_url for s in services.values()}
    assert urls == {"redis://redis:6379/0"}
    assert [p for name in ("api-1", "api-2") for p in services[name]["ports"]] == ["8001:8000", "8002:8000"]


def test_every_ocqs_process_would_start_with_its_settings(compose):
    for name, service in ocqs_services(compose).items():
        settings = settings_of(service)
        assert settings.api_keys == ["key-one", "key-two"], name
        assert exposure_problems(settings) == [] and settings.host == "0.0.0.0", name


def test_the_viewer_follows_the_store_and_only_the_proxy_publishes_it(compose):
    services = ocqs_services(compose)
    viewer = settings_of(services["viewer"])
    assert viewer.viewer and viewer.viewer_follow and viewer.viewer_port == 8080
    assert "ports" not in services["viewer"]
    assert not any(settings_of(services[n]).viewer for n in ("api-1", "api-2"))
    proxy = compose["services"]["viewer-proxy"]
    assert proxy["ports"] == ["8080:8080"]
    template = (ROOT / proxy["volumes"][0].split(":")[0]).read_text()
    assert '"Bearer ${OCQS_VIEWER_KEY}"  1;' in template and "return 401;" in template
    assert "proxy_pass http://viewer:8080;" in template and "Upgrade $http_upgrade" in template


def test_the_keys_must_be_given(compose):
    for service in ocqs_services(compose).values():
        assert service["environment"]["OCQS_API_KEYS"].startswith("${OCQS_API_KEYS:?")
