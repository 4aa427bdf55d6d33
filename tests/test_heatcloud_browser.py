"""``/models/heatcloud`` in real Chromium against a real server, every outside request blocked.

A researcher opens the viewer from ``/models`` for a stored knife scene under the current
model: the point cloud is drawn, dragging turns it (the pixels change), the height slider
moves the slice (its title and pixels change), the held axis reloads the cloud; the console
stays clean. Screenshots go to ``$PLANIT_SCREENSHOT_DIR`` when it is set, else to the
test's temporary directory.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from app.db import SessionFactory, transaction
from app.services import manipulation
from app.settings import Settings
from planit.manipulation.simulator import TRUE_PARAMS
from tests.browser_fence import Fence
from tests.helpers import CHROMIUM, serving
from tests.manipulation_fixtures import reachable_scene, store_manipulation_model

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed"),
]


@pytest.fixture
def base_url(settings: Settings, session_factory: SessionFactory) -> Iterator[str]:
    if not settings.is_sqlite:
        pytest.skip("the page does not depend on the database backend; SQLite is enough")
    with transaction(session_factory) as session:
        manipulation.add_scene(session, reachable_scene("knife", scene_id="knife-0"), seed=None)
    store_manipulation_model(session_factory, TRUE_PARAMS)
    with serving(settings) as base:
        yield base


def pixels(page: Page, selector: str) -> str:
    data: str = page.eval_on_selector(selector, "c => c.toDataURL('image/png')")
    return data


def test_the_viewer_rotates_and_slices(browser: Browser, base_url: str, shots: Path) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    fence = Fence(page, base_url)
    console: list[str] = []
    page.on("console", lambda m: console.append(m.text) if m.type == "error" else None)
    page.goto(f"{base_url}/models")
    page.click("text=Turn and slice a stored scene's heat cloud")
    page.wait_for_selector("#cloud[data-ready=true]", timeout=20_000)
    assert page.locator("#scene").input_value() == "knife-0"
    assert "Model version" in page.locator("#status").inner_text()

    before = pixels(page, "#cloud")
    yaw = page.get_attribute("#cloud", "data-yaw")
    box = page.locator("#cloud").bounding_box()
    assert box is not None
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 120, cy + 40, steps=6)
    page.mouse.up()
    # Selectors, not wait_for_function: its polling evaluates strings, which the CSP forbids.
    page.wait_for_selector(f'#cloud:not([data-yaw="{yaw}"])', timeout=10_000)
    assert pixels(page, "#cloud") != before
    page.screenshot(path=str(shots / "heatcloud-1280.png"), full_page=True)

    title = page.locator("#slice-title").inner_text()
    slice_before = pixels(page, "#slice")
    cloud_before = pixels(page, "#cloud")
    k = int(page.get_attribute("#slice", "data-k") or "0")
    page.locator("#height").fill(str(k + 2))
    page.wait_for_selector(f'#slice[data-k="{k + 2}"]', timeout=10_000)
    assert page.locator("#slice-title").inner_text() != title
    assert "Slice at z = " in page.locator("#slice-title").inner_text()
    assert pixels(page, "#slice") != slice_before
    assert pixels(page, "#cloud") != cloud_before  # the slice's cells are marked in the cloud

    page.select_option("#axis", "-x")
    page.wait_for_selector("#cloud[data-ready=true]", timeout=20_000)
    assert pixels(page, "#slice") != slice_before

    assert fence.blocked == []
    assert fence.errors == []
    assert console == []
    context.close()
