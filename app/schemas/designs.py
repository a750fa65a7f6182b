"""Saved designs, their summary and report, and the users who own them."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from .actuator import ActuatorIn, GeometryOut
from .common import CompressionMode, Strict, WarningOut, plain_json
from .detailed import DetailedIn
from .requirements import DetailedCheckOut, RapidIn, RequirementsIn


class DesignContent(Strict):
    """Everything a user keeps of a design: the inputs of each stage and the chosen results."""

    rapid: RapidIn | None = Field(None, description="Rapid-design requirements")
    chosen_point: dict[str, float] | None = Field(None, description="Chosen (r, L_f) and what came with it [SI]")
    detailed: DetailedIn | None = Field(None, description="Detailed-design inputs")
    identified: ActuatorIn | None = Field(None, description="Identified-evaluation inputs")
    results: dict[str, Any] = Field(default_factory=dict, description="Chosen results, free-form JSON (at most 32 "
                                    "levels deep, finite numbers)")
    notes: str = Field("", max_length=20_000)

    @model_validator(mode="after")
    def _plain(self):
        plain_json(self.results, "results")
        plain_json(self.chosen_point, "chosen_point")
        return self


class DesignIn(Strict):
    name: str = Field(min_length=1, max_length=200, description="Name shown to the user")
    content: DesignContent = Field(default_factory=DesignContent)


class DesignUpdate(DesignIn):
    version: int | None = Field(None, ge=1, description="If given, the update fails with 409 unless the stored "
                                                        "design still has this version (no lost updates)")


class DesignSummary(BaseModel):
    id: str
    name: str
    version: int
    created_at: str
    updated_at: str


class DesignOut(DesignSummary):
    content: DesignContent


class DesignExport(Strict):
    format: Literal["bifac3-design"] = "bifac3-design"
    format_version: Literal[1] = 1
    name: str = Field(min_length=1, max_length=200)
    content: DesignContent
    exported_at: str | None = None


class EnvelopeOut(BaseModel):
    outer_diameter: float = Field(description="2 (r_e + the external membrane's bulge) at the shortest working "
                                              "length [m]")
    length: float = Field(description="Longest working plate distance L_max [m]")
    L_min: float = Field(description="Shortest working plate distance, where the diameter is taken [m]")


class SummaryForcesOut(BaseModel):
    pressure: float = Field(description="The requirement's supply pressure [Pa gauge]")
    min_tensile: float = Field(description="Smallest tension force over the working stroke, ideal model [N]")
    min_compressive: float = Field(description="Smallest push (magnitude) of the compression mode over the "
                                               "working stroke, ideal model [N]")
    compression_mode: CompressionMode


class ModeValues(BaseModel):
    tension: float | None = None
    compression_a: float | None = None
    compression_b: float | None = None


class SummaryStepsOut(BaseModel):
    pressure: float = Field(description="Supply step from ambient [Pa gauge]")
    L: float = Field(description="Fixed plate distance [m]")
    t99: ModeValues = Field(description="Time to reach and stay within 1 % of the final force change, per mode "
                                        "[s]; null: the step did not settle (see `notes`)")
    F_final: ModeValues = Field(description="Force at equilibrium per mode, tensile positive [N]")


class DesignSummaryOut(BaseModel):
    id: str
    name: str
    version: int = Field(description="The design's version (GET /designs/{id})")
    model_version: str = Field(description="Version of the installed bifac3 package that computed this")
    geometry: GeometryOut = Field(description="content.detailed's geometry, else content.identified's, else its "
                                              "preset's [m]")
    requirements: RequirementsIn | None = Field(description="content.rapid (null: none)")
    check: DetailedCheckOut | None = Field(description="POST /detailed/check, ideal model (null without "
                                                       "requirements)")
    check_identified: DetailedCheckOut | None = Field(
        description="The same with the identified model, the design's identified parameters and supply (the "
                    "prototype's where absent), with the response time")
    envelope: EnvelopeOut | None = Field(description="Over the requirements' stroke, else the geometry's working "
                                                     "range (null: the stroke does not fit)")
    stroke: float = Field(description="Tensile stroke of the ideal model [m]")
    forces: SummaryForcesOut | None = Field(description="At the requirement's supply pressure over the working "
                                                        "stroke (null without requirements)")
    steps: SummaryStepsOut = Field(description="Isometric step responses of the three modes, identified model and "
                                               "supply, in the middle of the working stroke")
    warnings: list[WarningOut] = Field(description="Every validity warning of the checks and of the steps")
    notes: list[str] = Field(description="What was not computed, or taken by default, and why")


class UserOut(BaseModel):
    name: str
    admin: bool
    revoked: bool
    created_at: str
