"""``/explore`` in real Chromium against a real server, with every outside request blocked.

A researcher picks the watching room and the current (learned) model, sees its cost
map, hovers over the line between the watcher and the TV to read the cost and who
causes it, and clicks a start and a goal on either side of it: the shortest and the
learned plan are drawn with their lengths and costs. The same on a 360 px phone,
with taps. Screenshots go to ``$PLANIT_SCREENSHOT_DIR`` when it is set (that is how
``docs/img/explore-*.png`` are made), else to the test's temporary directory.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from app.db import SessionFactory, transaction
from app.services import world
from app.settings import Settings
from planit.dataset import EnvironmentRecord
from planit.world.describe import describe
from tests.browser_fence import Fence
from tests.helpers import CHROMIUM, serving
from tests.planning_fixtures import GOAL, START, learned, watching_room
from tests.research_fixtures import store_model

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]

#: The page's canvas margin, CSS pixels (static/explore.js, ``layout``).
CANVAS_MARGIN_PX = 12


@pytest.fixture
def base_url(settings: Settings, session_factory: SessionFactory) -> Iterator[str]:
    if not settings.is_sqlite:
        pytest.skip("the page does not depend on the database backend; SQLite is enough")
    spec = watching_room()
    with transaction(session_factory) as session:
        world.add_environments(
            session,
            [EnvironmentRecord(id=spec.id, description=describe(spec), seed=None, spec=spec)],
        )
    store_model(session_factory, learned())
    with serving(settings) as base:
        yield base


def page_point(page: Page, x: float, y: float) -> tuple[float, float]:
    """Where the floor point (x, y) metres is on the page (the canvas draws +y up)."""
    box = page.locator("#map").bounding_box()
    assert box is not None
    x0, _, x1, y1 = watching_room().room.bounds
    scale = (box["width"] - 2 * CANVAS_MARGIN_PX) / (x1 - x0)
    return (
        box["x"] + CANVAS_MARGIN_PX + (x - x0) * scale,
        box["y"] + CANVAS_MARGIN_PX + (y1 - y) * scale,
    )


def open_explorer(
    browser: Browser, base_url: str, width: int, height: int, *, touch: bool
) -> tuple[Page, Fence]:
    context = browser.new_context(viewport={"width": width, "height": height}, has_touch=touch)
    page = context.new_page()
    fence = Fence(page, base_url)
    page.goto(f"{base_url}/explore")
    page.wait_for_selector("#map[data-ready=true]", timeout=20_000)
    return page, fence


def plans_shown(page: Page) -> dict[str, tuple[float, float]]:
    page.wait_for_selector("#plans li:nth-child(2)", timeout=30_000)
    shown: dict[str, tuple[float, float]] = {}
    for item in page.locator("#plans li").all():
        kind = item.get_attribute("data-kind")
        assert kind is not None
        length = float(item.locator(".length").inner_text())
        cost = float(item.locator(".cost").inner_text())
        shown[kind] = (length, cost)
    return shown


def test_explore_shows_cost_blame_and_two_plans(
    browser: Browser, base_url: str, shots: Path
) -> None:
    page, fence = open_explorer(browser, base_url, 1280, 900, touch=False)
    assert page.locator("#room").input_value() == "watching-room"
    assert "(current)" in page.locator("#model option:checked").inner_text()
    # Between the watcher (3.6, 2.5) and the TV (0.25, 2.5): costly, because of watching.
    page.mouse.move(*page_point(page, 2.0, 2.5))
    hover = page.locator("#hover").inner_text()
    assert re.search(r"cost \d+\.\d+", hover), hover
    assert "watching (watcher → tv-1)" in hover
    cost_in_sight = float(re.findall(r"cost (\d+\.\d+)", hover)[0])
    page.mouse.move(*page_point(page, 6.5, 0.5))  # a far corner
    far = float(re.findall(r"cost (\d+\.\d+)", page.locator("#hover").inner_text())[0])
    assert far < cost_in_sight
    page.mouse.click(*page_point(page, *START))
    page.mouse.click(*page_point(page, *GOAL))
    shown = plans_shown(page)
    assert set(shown) == {"shortest", "learned"}
    assert shown["learned"][0] > shown["shortest"][0]  # it goes around…
    assert shown["learned"][1] < shown["shortest"][1]  # …and costs less
    page.screenshot(path=str(shots / "explore-1280.png"), full_page=True)
    assert fence.blocked == []
    assert fence.errors == []


def test_explore_works_on_a_phone(browser: Browser, base_url: str, shots: Path) -> None:
    page, fence = open_explorer(browser, base_url, 360, 740, touch=True)
    width = page.evaluate("document.scrollingElement.scrollWidth")
    assert width <= 360  # nothing sticks out sideways
    page.locator("#map").scroll_into_view_if_needed()
    page.touchscreen.tap(*page_point(page, *START))
    page.touchscreen.tap(*page_point(page, *GOAL))
    shown = plans_shown(page)
    assert set(shown) == {"shortest", "learned"}
    page.screenshot(path=str(shots / "explore-360.png"), full_page=True)
    assert fence.blocked == []
    assert fence.errors == []
