"""The wire models derive from the planner's report types: one definition each.

Every field of a report type appears in the service's OpenAPI document under the same
name, so a field added to the type reaches the response and its documentation with no
second edit (and none can drift, as the copies once did).
"""

from __future__ import annotations

import dataclasses

import pytest

from planner.checks.verify import Ratios, Verification
from planner.dynamics.scaling import DynamicsReport, ScaledSegment
from planner.plan import JointReport
from planner.refine import RefineReport
from planner.wire import PlanResponse, Report
from server import Settings, create_app

REPORT_TYPES = [JointReport, Verification, Ratios, DynamicsReport, ScaledSegment, RefineReport]


@pytest.fixture(scope="module")
def components() -> dict:
    return create_app(Settings()).openapi()["components"]["schemas"]


@pytest.mark.parametrize("cls", REPORT_TYPES, ids=lambda c: c.__name__)
def test_every_field_of_a_report_type_is_in_the_openapi_document(components, cls):
    names = {k for k in components if k == cls.__name__ or k.startswith(cls.__name__ + "-")}
    assert names, f"{cls.__name__} is not a component of the OpenAPI document"
    for name in names:
        assert set(components[name]["properties"]) == {f.name for f in dataclasses.fields(cls)}, name


def test_the_report_uses_the_report_types_themselves():
    fields = Report.model_fields
    assert fields["checks"].annotation is Verification
    assert fields["per_joint"].annotation == list[JointReport]
    assert fields["dynamics"].annotation == DynamicsReport | None
    assert fields["refine"].annotation == RefineReport | None
    assert PlanResponse.model_fields["report"].annotation is Report


def test_a_field_added_to_a_report_type_appears_in_the_json_schema():
    """A subclass with one more field stands for "a field added": the schema built from the
    report type carries it with no other edit."""
    from pydantic import BaseModel, Field
    from pydantic.dataclasses import dataclass

    @dataclass
    class Extended(RefineReport):
        new_figure: float = Field(0.0, description="a figure added to the report type")

    class Wire(BaseModel):
        refine: Extended

    schema = Wire.model_json_schema()
    assert "new_figure" in schema["$defs"]["Extended"]["properties"]
    assert Wire(refine=Extended(new_figure=2.5)).model_dump()["refine"]["new_figure"] == 2.5
