"""``/robots`` and URDF robots through the service: a robot given by its URDF in ``POST /plan``,
registered with ``POST /robots`` and planned by name, still there after a restart of the
``serve`` process, one key's robots invisible to another, hostile URDFs refused."""

from __future__ import annotations

import math

import httpx
import numpy as np
import pinocchio as pin
import pytest

from planner.wire import PlanRequest
from tests.helpers.browser import app_with_client, running_service
from tests.helpers.responses import assert_pieces_verified
from tests.helpers.urdf import (
    BILLION_LAUGHS,
    EXTERNAL_ENTITY,
    SCRIPT_LINK,
    THREE_JOINT_LIMITS,
    THREE_JOINT_URDF,
    three_joint_request,
)


@pytest.fixture
def anyio_backend():
    return "asyncio"


def _torques_by_pinocchio(out: dict) -> np.ndarray:
    """The response's samples through Pinocchio's own model of the URDF as given (its
    continuous joint configured by cos and sin), in SI units."""
    model = pin.buildModelFromXML(THREE_JOINT_URDF)
    data = model.createData()
    s = out["samples"]
    f = np.array([math.pi / 180.0, math.pi / 180.0, 1.0])  # deg, deg, m
    q, v, a = (np.asarray(s[k]) * f for k in ("position", "velocity", "acceleration"))
    return np.array([pin.rnea(model, data, np.array([qi[0], math.cos(qi[1]), math.sin(qi[1]), qi[2]]), vi, ai)
                     for qi, vi, ai in zip(q, v, a)])


def _verified(out: dict, body: dict) -> None:
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    assert_pieces_verified(out, PlanRequest.model_validate(body))


@pytest.mark.anyio
async def test_a_urdf_robot_plans_with_its_limits_and_its_torques_are_pinocchios(tmp_path):
    body = three_joint_request("deg")
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        r = await client.post("/plan", json=body)
    assert r.status_code == 200, r.text[:2000]
    out = r.json()
    _verified(out, body)
    assert out["joint_names"] == ["shoulder", "wrist", "slide"]
    assert out["joint_kinds"] == ["revolute", "continuous", "prismatic"]
    tau = np.asarray(out["samples"]["torque"])
    np.testing.assert_allclose(tau, _torques_by_pinocchio(out), rtol=1e-9, atol=1e-9)
    ratio = out["report"]["checks"]["max_ratio"]
    assert max(ratio["velocity"]) <= 1.0 + 1e-9 and max(ratio["torque"]) <= 1.0
    # the limits came from the URDF and joint_limits: the fastest joint meets one of them
    assert max(max(ratio[k]) for k in ("velocity", "acceleration", "jerk")) > 0.99


@pytest.mark.anyio
async def test_a_registered_robot_is_planned_by_name_listed_and_removed(tmp_path):
    spec = {"name": "tri-arm", "urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS,
            "description": "three joints"}
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        r = await client.post("/robots", json=spec)
        assert r.status_code == 201, r.text
        shown = r.json()
        assert shown["joint_kinds"] == ["revolute", "continuous", "prismatic"] and shown["has_dynamics"]
        assert shown["upper_rad"][1] is None and shown["velocity"] == [2.0, 2.5, 0.5] and not shown["builtin"]
        assert (await client.post("/robots", json=spec)).status_code == 409  # the name is taken
        assert (await client.post("/robots", json={**spec, "name": "ur5"})).status_code == 409  # built in
        assert (await client.post("/robots", json={**spec, "name": "bad name!"})).status_code == 422
        assert "tri-arm" in [x["name"] for x in (await client.get("/robots")).json()]
        body = {**three_joint_request("deg"), "robot": "tri-arm"}
        r = await client.post("/plan", json=body)
        assert r.status_code == 200, r.text[:2000]
        _verified(r.json(), body)
        assert (await client.get(f"/plans/{r.headers['X-Plan-Id']}")).status_code == 200
        assert (await client.delete("/robots/ur5")).status_code == 403
        assert (await client.delete("/robots/tri-arm")).status_code == 204
        assert (await client.get("/robots/tri-arm")).status_code == 404
        r = await client.post("/plan", json=body)
        assert r.status_code == 422 and "tri-arm" in r.text


def test_a_registered_robot_outlives_the_serve_process(tmp_path):
    spec = {"name": "tri-arm", "urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}
    body = {**three_joint_request("deg", sample_rate=0), "robot": "tri-arm"}
    with running_service(viewer=False, example=False, data_dir=tmp_path) as (base, _health):
        r = httpx.post(base + "/robots", json=spec, timeout=60, trust_env=False)
        assert r.status_code == 201, r.text
        first = httpx.post(base + "/plan", json=body, timeout=300, trust_env=False)
        assert first.status_code == 200, first.text[:2000]
    with running_service(viewer=False, example=False, data_dir=tmp_path) as (base, _health):
        shown = httpx.get(base + "/robots/tri-arm", timeout=60, trust_env=False)
        assert shown.status_code == 200 and shown.json()["joint_names"] == ["shoulder", "wrist", "slide"]
        again = httpx.post(base + "/plan", json=body, timeout=300, trust_env=False)
        assert again.status_code == 200, again.text[:2000]
    out = again.json()
    _verified(out, {**body, "robot": {"urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}})
    assert out["total_time"] == first.json()["total_time"]


@pytest.mark.anyio
async def test_one_keys_robots_are_invisible_to_another(tmp_path):
    spec = {"name": "mine", "urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}
    a, b = {"Authorization": "Bearer key-a"}, {"Authorization": "Bearer key-b"}
    async with app_with_client(data_dir=tmp_path, api_keys=["key-a", "key-b"]) as (_app, client):
        assert (await client.post("/robots", json=spec)).status_code == 401
        assert (await client.post("/robots", json=spec, headers=a)).status_code == 201
        assert (await client.get("/robots/mine", headers=a)).status_code == 200
        assert (await client.get("/robots/mine", headers=b)).status_code == 404
        assert "mine" not in [x["name"] for x in (await client.get("/robots", headers=b)).json()]
        body = {**three_joint_request("deg", sample_rate=0), "robot": "mine"}
        assert (await client.post("/plan", json=body, headers=b)).status_code == 422
        assert (await client.delete("/robots/mine", headers=b)).status_code == 404
        r = await client.post("/plan", json=body, headers=a)
        assert r.status_code == 200, r.text[:2000]
        # b may register its own robot under the same name
        assert (await client.post("/robots", json=spec, headers=b)).status_code == 201


@pytest.mark.anyio
@pytest.mark.parametrize("text", [BILLION_LAUGHS, EXTERNAL_ENTITY], ids=["bomb", "external-entity"])
async def test_a_hostile_urdf_is_a_422_naming_the_robot(tmp_path, text):
    body = {**three_joint_request("deg", sample_rate=0)}
    body["robot"] = {"urdf": text}
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        r = await client.post("/plan", json=body)
        assert r.status_code == 422 and "DTD" in r.text
        assert r.json()["detail"][0]["loc"][:2] == ["body", "robot"]
        r = await client.post("/robots", json={"name": "evil", "urdf": text})
        assert r.status_code == 422 and "robot.urdf" in r.text
        assert (await client.get("/robots/evil")).status_code == 404  # nothing half-done


@pytest.mark.anyio
async def test_a_urdf_over_the_body_limit_is_a_413(tmp_path):
    big = THREE_JOINT_URDF.replace("<robot name=\"tri\">", "<robot name=\"tri\"><!--" + "x" * 300_000 + "-->")
    async with app_with_client(data_dir=tmp_path, max_request_bytes=200_000) as (_app, client):
        r = await client.post("/robots", json={"name": "big", "urdf": big})
        assert r.status_code == 413
        body = three_joint_request("deg", sample_rate=0)
        body["robot"]["urdf"] = big
        assert (await client.post("/plan", json=body)).status_code == 413


@pytest.mark.anyio
async def test_a_link_named_script_is_data_not_markup(tmp_path):
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        r = await client.post("/robots", json={"name": "odd", "urdf": SCRIPT_LINK, "joint_limits": THREE_JOINT_LIMITS})
        assert r.status_code == 201 and r.headers["content-type"].startswith("application/json")
        body = {**three_joint_request("deg", sample_rate=0), "robot": "odd"}
        r = await client.post("/plan", json=body)
        assert r.status_code == 200, r.text[:2000]
        _verified(r.json(), body)
