"""/docs and /redoc without a browser: the pages and every file they load answer 200 under the app's
CSP, the HTML has no inline script and no URL of another host, and the prefix of a reverse proxy
(root_path) is carried into every URL."""

import warnings
from html.parser import HTMLParser

import pytest

from app import api_docs
from app.guards import CSP
from app.main import STATIC_DIR, create_app
from app.settings import Settings

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

URL_ATTRIBUTES = {"src", "href", "spec-url", "data-openapi-url"}
MEDIA_TYPES = {".js": "text/javascript", ".css": "text/css", ".json": "application/json", ".svg": "image/svg+xml"}


class Page(HTMLParser):
    """The scripts of an HTML page (src or None for an inline one), its URLs and event-handler attributes."""

    def __init__(self, html: str):
        super().__init__()
        self.scripts, self.urls, self.handlers = [], [], []
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "script":
            self.scripts.append(attrs.get("src"))
        self.urls += [v for k, v in attrs.items() if k in URL_ATTRIBUTES]
        self.handlers += [k for k in attrs if k.startswith("on")]


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_page_and_its_assets_answer_under_the_csp(client, path):
    r = client.get(path)
    assert r.status_code == 200 and r.headers["content-security-policy"] == CSP
    page = Page(r.text)
    assert page.scripts and None not in page.scripts, "an inline <script> is refused by the CSP"
    assert page.handlers == []
    assert "http://" not in r.text and "https://" not in r.text
    assert "/openapi.json" in page.urls
    for url in page.urls:
        assert url.startswith("/") and not url.startswith("//"), url
        asset = client.get(url)
        assert asset.status_code == 200, url
        assert asset.headers["content-security-policy"] == CSP, url
        assert asset.headers["content-type"].startswith(MEDIA_TYPES[url[url.rindex("."):]]), url


def test_vendor_files_are_the_installed_packages(client):
    for name in ("swagger-ui-bundle.js", "swagger-ui.css"):
        r = client.get("/vendor/" + name)
        assert r.content == (api_docs.ASSETS_DIR / name).read_bytes()
        assert "max-age" in r.headers["cache-control"]
    original = (api_docs.ASSETS_DIR / "redoc.standalone.js").read_bytes()
    served = client.get("/vendor/redoc.standalone.js").content
    assert api_docs.REDOC_LOGO_URL in original and api_docs.REDOC_LOGO_URL not in served
    assert served == original.replace(api_docs.REDOC_LOGO_URL, b"data:,")


def test_swagger_ui_asks_no_outside_validator():
    assert "validatorUrl: null" in (STATIC_DIR / "js" / "api-docs.js").read_text()


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_pages_carry_the_root_path(tmp_path, path):
    with TestClient(create_app(Settings(database=str(tmp_path / "r.sqlite3"), root_path="/bifac3"))) as c:
        urls = Page(c.get(path).text).urls
        assert urls and all(u.startswith("/bifac3/") for u in urls), urls
        assert "/bifac3/openapi.json" in urls


def test_docs_pages_are_not_api_operations(client):
    paths = client.get("/openapi.json").json()["paths"]
    assert not [p for p in paths if p in ("/docs", "/redoc") or p.startswith("/vendor/")]
