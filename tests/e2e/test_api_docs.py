"""/docs (Swagger UI) and /redoc (ReDoc) in a real browser with the network cut off: every operation
of the OpenAPI document renders, nothing is asked of another host, nothing breaks the app's
Content-Security-Policy and nothing is written to the console as an error."""

from urllib.parse import urlsplit

import pytest

from .conftest import screenshot

pytestmark = pytest.mark.slow  # Chromium against a real server

HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}
RECORD_CSP_VIOLATIONS = """
window.cspViolations = [];
document.addEventListener("securitypolicyviolation",
    (e) => window.cspViolations.push(`${e.violatedDirective} ${e.blockedURI}`));
"""


class Offline:
    """A browser page whose requests to any host but the test server are aborted and recorded,
    with the console errors and CSP violations it met."""

    def __init__(self, browser, server):
        self.host = urlsplit(server).netloc
        self.outside, self.console = [], []
        self.context = browser.new_context(viewport={"width": 1400, "height": 1000})
        self.context.route("**/*", self._route)
        self.context.add_init_script(RECORD_CSP_VIOLATIONS)
        self.page = self.context.new_page()
        # a request the CSP blocks never reaches the route, but the page still announces it
        self.page.on("request", lambda r: self._note(r.url))
        self.page.on("console", lambda m: self.console.append(m.text)
                     if m.type == "error" or "Content Security Policy" in m.text else None)
        self.page.on("pageerror", lambda e: self.console.append(str(e)))

    def _outside(self, url: str) -> bool:
        parts = urlsplit(url)
        return parts.scheme not in ("data", "blob") and parts.netloc != self.host

    def _note(self, url: str) -> None:
        if self._outside(url) and url not in self.outside:
            self.outside.append(url)

    def _route(self, route):
        if self._outside(route.request.url):
            self._note(route.request.url)
            route.abort()
        else:
            route.continue_()

    def assert_clean(self):
        violations = self.page.evaluate("window.cspViolations")
        assert (self.outside, violations, self.console) == ([], [], [])


@pytest.fixture
def offline(browser, server):
    o = Offline(browser, server)
    yield o
    o.context.close()


@pytest.fixture
def spec(offline, server):
    r = offline.page.request.get(server + "/openapi.json")
    assert r.ok
    return r.json()


def down_to(page, bottom, top=None, margin: float = 12) -> dict:
    """A screenshot clip, in page coordinates, the page's width, from ``top`` (or the page's top) to
    the bottom of ``bottom`` (locators)."""
    def box(locator):
        return locator.evaluate("el => { const r = el.getBoundingClientRect(); "
                                "return {top: r.top + scrollY, bottom: r.bottom + scrollY}; }")
    y = max(box(top)["top"] - margin, 0) if top is not None else 0
    return {"x": 0, "y": y, "width": page.viewport_size["width"], "height": box(bottom)["bottom"] + margin - y}


def operations(spec) -> list[tuple[str, str]]:
    return sorted((path, method) for path, item in spec["paths"].items() for method in item if method in HTTP_METHODS)


def test_swagger_ui_renders_every_operation_offline(offline, server, spec):
    page = offline.page
    expected = operations(spec)
    assert len(expected) >= 26  # the app's endpoints: an empty document must not pass
    page.goto(server + "/docs")
    page.wait_for_selector(".opblock", timeout=30_000)
    rendered = page.evaluate("""() => [...document.querySelectorAll('.opblock')].map(el => [
        el.querySelector('.opblock-summary-path').dataset.path,
        el.querySelector('.opblock-summary-method').textContent.toLowerCase()])""")
    assert sorted(map(tuple, rendered)) == expected
    assert page.evaluate("window.versions.swaggerUI.version").startswith("5.")
    screenshot(page, "api-docs", clip=down_to(page, page.locator(".opblock-tag-section").last))

    # One operation opens and documents its request body, units included.
    forces = page.locator("#operations-forces-forces_api_v1_forces_post")
    forces.locator(".opblock-summary").click()
    forces.locator("button[data-name='model']").first.click()  # the "Schema" tab of the request body
    schema = forces.locator(".model-box article[data-json-schema-level='0']").first
    assert schema.locator(".json-schema-2020-12__title").first.inner_text() == "ForcesIn"
    properties = schema.locator("article[data-json-schema-level='1'] > .json-schema-2020-12-head "
                                ".json-schema-2020-12__title").all_inner_texts()
    assert properties == list(spec["components"]["schemas"]["ForcesIn"]["properties"])
    geometry = schema.locator("article[data-json-schema-level='1']", has_text="geometry").first
    geometry.locator(".json-schema-2020-12-expand-deep-button").first.click()
    assert "Connection radius of the external membrane [m]" in geometry.inner_text()
    screenshot(page, "api-docs-operation",
               clip=down_to(page, forces.locator(".opblock-section-request-body"), top=forces))

    # "Try it out" calls the API from the page (connect-src 'self').
    health = page.locator("#operations-service-health_api_v1_health_get")
    health.locator(".opblock-summary").click()
    health.locator("button.try-out__btn").click()
    health.locator("button.execute").click()
    live = health.locator(".live-responses-table .response")
    live.wait_for()
    assert live.locator(".response-col_status").inner_text().strip() == "200"
    assert '"status": "ok"' in live.inner_text()
    offline.assert_clean()


def test_redoc_renders_every_operation_offline(offline, server, spec):
    page = offline.page
    expected = sorted(op["operationId"] for item in spec["paths"].values()
                      for method, op in item.items() if method in HTTP_METHODS)
    page.goto(server + "/redoc")
    page.wait_for_selector("[data-section-id^='operation/']", timeout=30_000)
    sections = page.evaluate("""() => [...document.querySelectorAll("[data-section-id^='operation/']")]
        .map(el => el.dataset.sectionId.slice('operation/'.length))""")
    menu = page.evaluate("""() => [...document.querySelectorAll("li[data-item-id*='/operation/']")]
        .map(el => el.dataset.itemId.split('/operation/')[1])""")
    assert sorted(sections) == expected and sorted(menu) == expected

    # The menu opens a group and goes to one of its operations, which shows its request schema.
    page.click("li[data-item-id='tag/measured-data'] > label")
    page.click("li[data-item-id$='/operation/supply_fit_api_v1_identified_supply_fit_post'] > label")
    page.wait_for_url("**/redoc#tag/measured-data/operation/supply_fit_api_v1_identified_supply_fit_post")
    section = page.locator("[data-section-id='operation/supply_fit_api_v1_identified_supply_fit_post']")
    text = section.inner_text()
    assert "/api/v1/identified/supply-fit" in text and "response_times" in text and "step" in text
    page.wait_for_timeout(300)  # the menu's scroll into view
    screenshot(page, "api-redoc", full_page=False)

    # Search runs in ReDoc's web worker (the reason for worker-src blob: in the CSP).
    # Without it the worker is refused and the search box finds nothing.
    page.fill("input[placeholder='Search...']", "supply")
    page.wait_for_function("() => (document.querySelector(\"[data-role='search:results']\") || {}).innerText"
                           "?.includes('Identify the supply parameters')", timeout=10_000)
    offline.assert_clean()
