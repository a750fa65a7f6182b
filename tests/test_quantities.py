"""app/quantities.py is the one description and set of bounds of each input: the schemas, the dashboard's
help and the command line's help read it; mirrored schemas have their library dataclass's fields."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
from pydantic import ValidationError

import bifac3_model as bm
from app import schemas
from app.quantities import QUANTITIES, engineering_unit, help_text, si_unit
from app.units import ENGINEERING, SI_UNITS, UNITS
from bifac3_model.design.requirements import RapidRequirements
from bifac3_model.identification.static_loop.diagnostics import Metrics

HELP_JS = Path(__file__).resolve().parent.parent / "static" / "js" / "help.js"

MIRRORS = [  # (schema, library dataclass, quantity group, fields of the dataclass the schema leaves out)
    (schemas.GeometryIn, bm.Geometry, "geometry", ()),
    (schemas.GeometryOut, bm.Geometry, "geometry", ()),
    (schemas.IdentifiedIn, bm.IdentifiedParameters, "identified", ()),
    (schemas.RapidIn, RapidRequirements, "rapid", ("radius_ratios",)),
    (schemas.LoadIn, bm.Load, "load", ()),
    (schemas.MetricsOut, Metrics, "metrics", ()),
]


@pytest.mark.parametrize(("model", "source", "group", "left_out"), MIRRORS, ids=lambda v: getattr(v, "__name__", v))
def test_a_mirrored_schema_has_its_dataclass_fields_in_order_with_the_table_descriptions(model, source, group,
                                                                                        left_out):
    assert list(model.model_fields) == [f.name for f in dataclasses.fields(source) if f.name not in left_out]
    properties = model.model_json_schema()["properties"]
    for name in model.model_fields:
        quantity = QUANTITIES.get(f"{group}.{name}")
        if quantity is not None:
            assert properties[name]["description"] == quantity.description, name


@pytest.mark.parametrize("model", [schemas.GeometryIn, schemas.IdentifiedIn, schemas.SupplyIn, schemas.RapidIn,
                                   schemas.LoadIn], ids=lambda m: m.__name__)
def test_request_fields_take_the_table_bounds(model):
    group = {"GeometryIn": "geometry", "IdentifiedIn": "identified", "SupplyIn": "supply", "RapidIn": "rapid",
             "LoadIn": "load"}[model.__name__]
    keys = {"ge": "minimum", "gt": "exclusiveMinimum", "le": "maximum", "lt": "exclusiveMaximum"}
    properties = model.model_json_schema()["properties"]
    checked = 0
    for key, quantity in QUANTITIES.items():
        if not key.startswith(group + "."):
            continue
        prop = properties[key.split(".", 1)[1]]
        for variant in prop.get("anyOf", [prop]):
            if variant.get("type") == "null":
                continue
            assert {keys[k]: v for k, v in quantity.bounds.items()} == {
                v: variant[v] for v in keys.values() if v in variant}, key
            checked += 1
    assert checked >= 4


def test_the_bounds_are_enforced_and_the_defaults_are_the_library():
    geometry = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
    with pytest.raises(ValidationError, match="less than or equal to 10"):
        schemas.GeometryIn(**geometry | {"r_e": 11.0})
    supply = schemas.SupplyIn(conductance_c=3e-8, conductance_i=3e-8, conductance_e=3e-8)
    library = bm.SupplyParameters(3e-8, 3e-8, 3e-8, dead_volumes=bm.DeadVolumes())
    assert supply.build() == library
    assert schemas.RapidIn(tensile_force=1.0, stroke=0.01, supply_pressure=1e5).build() == RapidRequirements(
        tensile_force=1.0, stroke=0.01, supply_pressure=1e5)
    with pytest.raises(ValidationError, match="supply_pressure"):
        schemas.RapidIn(tensile_force=1.0, stroke=0.01)  # required by the API, though the library has a default


def test_every_description_names_its_si_unit():
    for key, quantity in QUANTITIES.items():
        unit = si_unit(key)
        assert f"[{unit}" in quantity.description, key
        assert unit in ENGINEERING or unit == "m/s", (key, unit)


@pytest.mark.parametrize(("name", "unit", "text"), [
    ("rapid.stroke", None, "working stroke [mm]"),
    ("rapid.supply_pressure", None, "largest supply pressure [kPa gauge]"),
    ("identified.k", None, "axial stiffness of the membranes, eq. (18) [N/mm]"),
    ("supply.conductance_e", None, "sonic conductance of the external port [dm^3/(s bar)]"),
    ("supply.critical_pressure_ratio", None, "ISO 6358 critical pressure ratio b [-]"),
    ("load.mass", None, "moving mass [kg]"),
    ("rapid.response_time", "ms", "longest acceptable t99 of a supply step, tension and the compression mode, over "
                                  "the stroke [ms]; checked at stage 3 (identified model and supply)"),
])
def test_help_text_is_the_description_in_the_engineering_unit(name, unit, text):
    assert help_text(name, unit) == text


def test_engineering_units():
    assert engineering_unit("geometry.r_e") == "mm"
    assert engineering_unit("identified.c_c") == "deg"
    assert engineering_unit("simulate.v0") == "m/s"  # no other unit of a velocity
    for si, (quantity, unit) in ENGINEERING.items():
        assert SI_UNITS[quantity] == si and UNITS[quantity][si] == 1.0
        assert unit in UNITS[quantity]


def test_the_dashboard_help_names_fields_the_api_describes(tmp_path):
    """Each input of static/js/help.js that takes its help from /openapi.json names a field that has a
    description there (a renamed field would leave the help without it)."""
    from app.main import create_app
    from app.settings import Settings

    document = create_app(Settings(database=str(tmp_path / "db.sqlite3"))).openapi()["components"]["schemas"]
    fields = re.findall(r'api\("(\w+)\.(\w+)"', HELP_JS.read_text())
    assert len(fields) >= 30
    for schema, field in fields:
        assert document[schema]["properties"][field].get("description"), (schema, field)
