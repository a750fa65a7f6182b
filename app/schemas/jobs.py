"""Background jobs as the API reports them."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

JobStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]


class JobState(BaseModel):
    """What every job says of itself (a job of /api/v1/jobs, a loop of /api/v1/loops)."""

    id: str
    status: JobStatus
    progress: float = Field(description="Fraction done [-]")
    message: str = Field(description="What it is doing now, or how it ended")
    cancel_requested: bool
    created_at: str
    updated_at: str
    error: dict[str, Any] | None = Field(None, description="Why it failed: loc, msg, type")


class JobOut(JobState):
    kind: str = Field(description="What the job does, e.g. 'supply_loop'")
    result: dict[str, Any] | None = Field(None, description="The answer, once done (the endpoint's own response)")


class LoopJobOut(JobState):
    report: dict[str, Any] | None = Field(None, description="The loop's report once done (as POST "
                                                            "/api/v1/identified/loop answers)")
