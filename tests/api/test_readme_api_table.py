"""The README's "The REST API" table lists every endpoint of the app, and nothing else: an endpoint
added without a row, or a row left behind by a removed or renamed one, fails here."""

import re
from pathlib import Path

import pytest

from app.main import create_app
from app.settings import Settings

README = Path(__file__).resolve().parents[2] / "README.md"
SECTION = "## The REST API"
HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}
ENTRY = re.compile(r"(GET|POST|PUT|PATCH|DELETE|HEAD|OPTIONS) (/\S*)")


def readme_endpoints(markdown: str) -> list[tuple[str, str]]:
    """(METHOD, path) of each `` `METHOD /path` `` in the first column of the section's
    ``| endpoint | what |`` table; ValueError for a row that is not in that form."""
    section = markdown.split(SECTION + "\n", 1)[1].split("\n## ", 1)[0]
    lines = section.splitlines()
    start = lines.index("| endpoint | what |") + 2  # after the header and its |---|---|
    entries = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        spans = re.findall(r"`([^`]*)`", cells[0])
        if len(cells) != 2 or not cells[1] or not spans or re.sub(r"`[^`]*`|[,\s]", "", cells[0]):
            raise ValueError(f"README row not as `METHOD /path`[, `METHOD /path`] | what: {line}")
        for span in spans:
            match = ENTRY.fullmatch(span)
            if not match:
                raise ValueError(f"README entry {span!r} is not `METHOD /path`: {line}")
            entries.append((match[1], match[2]))
    return entries


def app_endpoints(app) -> list[tuple[str, str]]:
    """(METHOD, path) of every operation of the OpenAPI document. That leaves out what is not an API
    endpoint: /docs, /redoc, /openapi.json, /vendor/... (include_in_schema=False) and the dashboard's
    static mount. (app.routes would not do: FastAPI 0.16x keeps included routers as opaque entries.)"""
    paths = app.openapi()["paths"]
    return sorted((method.upper(), path) for path, item in paths.items() for method in item if method in HTTP_METHODS)


def test_readme_lists_every_endpoint_and_no_other(db_path):
    listed = readme_endpoints(README.read_text(encoding="utf-8"))
    actual = app_endpoints(create_app(Settings(database=db_path)))
    assert len(actual) >= 26  # the endpoints there are today: an empty document must not pass
    duplicates = sorted({e for e in listed if listed.count(e) > 1})
    missing = sorted(set(actual) - set(listed))
    stale = sorted(set(listed) - set(actual))
    assert (missing, stale, duplicates) == ([], [], []), (
        f"README.md '{SECTION}' table: missing {[' '.join(e) for e in missing]}, "
        f"stale {[' '.join(e) for e in stale]}, listed twice {[' '.join(e) for e in duplicates]}")


@pytest.mark.parametrize("row", [
    "| `/api/v1/designs` | create and list |",  # no method
    "| `GET /api/v1/designs`, `/{id}` | shorthand path |",
    "| GET /api/v1/designs | not in backticks |",
    "| `GET /api/v1/designs` and more | text beside the entries |",
    "| `GET /api/v1/designs` |  |",  # no "what"
])
def test_malformed_rows_are_refused(row):
    markdown = f"{SECTION}\n\n| endpoint | what |\n|---|---|\n{row}\n\n## Next\n"
    with pytest.raises(ValueError, match="README"):
        readme_endpoints(markdown)


def test_several_entries_per_row_and_the_table_end():
    markdown = (f"{SECTION}\n\n| endpoint | what |\n|---|---|\n| `POST /a`, `GET /a` | both |\n"
                "| `DELETE /a/{id}` | one |\n\nText after.\n\n| endpoint | what |\n|---|---|\n| `GET /b` | other |\n")
    assert readme_endpoints(markdown) == [("POST", "/a"), ("GET", "/a"), ("DELETE", "/a/{id}")]
