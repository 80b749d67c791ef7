"""``GET /plans/{id}/trajectory.csv`` (issue 15): the kept plan as CSV, radians and SI.

The CSV is loaded with the stdlib ``csv`` module into its declared columns and compared to
the plan's exact pieces, evaluated here from the JSON (request units) on their own.
"""

from __future__ import annotations

import copy
import csv
import io
import math

import pytest

from planner.wire import PUMA_EXAMPLE
from tests.helpers.browser import app_with_client

QUANTITIES = ("position", "velocity", "acceleration", "jerk")


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture
async def client():
    async with app_with_client() as (_app, c):
        yield c


def derivative(piece: dict, t: float, d: int) -> float:
    s = t - piece["t0"]
    c = piece["coeffs"]
    return sum(math.perm(k, d) * c[k] * s ** (k - d) for k in range(d, len(c)))


def piece_at(pieces: list[dict], t: float) -> dict:
    """The piece starting at or before t (the last one at T), as the planner evaluates."""
    return next((p for p in pieces if p["t0"] <= t < p["t1"]), pieces[-1])


def load(text: str) -> tuple[list[str], list[dict[str, float]]]:
    reader = csv.DictReader(io.StringIO(text))
    rows = [{k: float(v) for k, v in r.items()} for r in reader]
    return list(reader.fieldnames), rows


def assert_matches_pieces(rows, body, f):
    for r in rows:
        t = r["t"]
        for name, pieces in zip(body["joint_names"], body["pieces"]):
            p = piece_at(pieces, t)
            for d, q in enumerate(QUANTITIES):
                want = derivative(p, t, d) * f
                assert r[f"{name}_{q}"] == pytest.approx(want, rel=1e-9, abs=1e-9), (name, q, t)


@pytest.mark.anyio
async def test_csv_of_the_puma_plan_in_radians_from_the_pieces(client):
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(search={"enabled": False}, sample_rate=20)
    resp = await client.post("/plan", json=req)
    assert resp.status_code == 200, resp.text
    body, pid = resp.json(), resp.headers["X-Plan-Id"]
    got = await client.get(f"/plans/{pid}/trajectory.csv")
    assert got.status_code == 200, got.text
    assert got.headers["content-type"].startswith("text/csv")
    assert "rad" in got.headers["x-units"]
    names = body["joint_names"]
    columns, rows = load(got.text)
    assert columns == (["t"] + [f"{n}_{q}" for n in names for q in QUANTITIES] + [f"{n}_effort" for n in names])
    assert [r["t"] for r in rows] == body["samples"]["t"]  # the plan's own sample instants
    assert rows[-1]["t"] == body["total_time"]
    assert_matches_pieces(rows, body, math.pi / 180)  # the request is in degrees: the CSV in radians
    for r, tau in zip(rows, body["samples"]["torque"]):
        assert [r[f"{n}_effort"] for n in names] == tau


@pytest.mark.anyio
async def test_csv_at_a_rate_and_for_a_plan_without_samples(client):
    req = {"robot": None, "via_points": [[0.0, 1.0], [1.0, -1.0], [0.5, 0.0]],
           "limits": {"velocity": [1.0, 2.0], "acceleration": [1.0, 3.0], "jerk": [3.0, 9.0]}, "sample_rate": 0}
    resp = await client.post("/plan", json=req)
    assert resp.status_code == 200, resp.text
    body, pid = resp.json(), resp.headers["X-Plan-Id"]
    columns, rows = load((await client.get(f"/plans/{pid}/trajectory.csv")).text)
    assert "joint1_effort" not in columns
    assert rows[1]["t"] == pytest.approx(0.01) and rows[-1]["t"] == body["total_time"]  # 100 Hz by default
    assert_matches_pieces(rows, body, 1.0)
    columns, rows = load((await client.get(f"/plans/{pid}/trajectory.csv", params={"rate": 7})).text)
    assert rows[1]["t"] == pytest.approx(1 / 7) and len(rows) == math.floor(body["total_time"] * 7 + 1e-9) + 2
    assert_matches_pieces(rows, body, 1.0)
    for bad in (0, -1, 20000, "fast"):
        assert (await client.get(f"/plans/{pid}/trajectory.csv", params={"rate": bad})).status_code == 422


@pytest.mark.anyio
async def test_csv_of_an_unknown_plan_is_404(client):
    got = await client.get("/plans/no-such-plan/trajectory.csv")
    assert got.status_code == 404
    assert "no-such-plan" in got.json()["detail"]


@pytest.mark.anyio
@pytest.mark.parametrize("field, value", [("velocity", 0), ("acceleration", -0.5), ("jerk", 1.5)])
async def test_scaling_outside_zero_one_is_422_naming_the_field(client, field, value):
    req = copy.deepcopy(PUMA_EXAMPLE)
    req["scaling"] = {field: value}
    resp = await client.post("/plan", json=req)
    assert resp.status_code == 422
    assert [e["loc"] for e in resp.json()["detail"]] == [["body", "scaling", field]]


@pytest.mark.anyio
async def test_csv_of_another_keys_plan_is_404(tmp_path):
    a, b = {"Authorization": "Bearer key-a-0123456789"}, {"Authorization": "Bearer key-b-0123456789"}
    req = {"robot": None, "via_points": [[0.0], [1.0]], "limits": {"velocity": [1.0], "acceleration": [1.0],
                                                                    "jerk": [1.0]}}
    async with app_with_client(data_dir=tmp_path, api_keys=["key-a-0123456789", "key-b-0123456789"]) as (_app, c):
        resp = await c.post("/plan", json=req, headers=a)
        assert resp.status_code == 200, resp.text
        pid = resp.headers["X-Plan-Id"]
        assert (await c.get(f"/plans/{pid}/trajectory.csv", headers=a)).status_code == 200
        assert (await c.get(f"/plans/{pid}/trajectory.csv", headers=b)).status_code == 404
        assert (await c.get(f"/plans/{pid}/trajectory.csv")).status_code == 401
