"""The API's users (BIFAC3_AUTH=token): listed for admins. Users are made and revoked with
``bifac3 users`` on the server, never through the API (a token is shown once, where it is made)."""

from __future__ import annotations

from fastapi import Depends, Request

from ..auth import require_admin
from ..routing import APIRouter
from ..schemas import ErrorResponse, UserOut

router = APIRouter(prefix="/api/v1/users", tags=["users"], responses={403: {"model": ErrorResponse}})


@router.get("", response_model=list[UserOut], summary="The API's users (admins only)",
            dependencies=[Depends(require_admin)])
def list_users(request: Request) -> list[UserOut]:
    """Every user, admin or not, revoked or not; tokens are never shown again. 403 for a user who
    is not an admin."""
    return [UserOut(**u) for u in request.app.state.store.list_users()]
