"""The web app in a real browser: Debian's headless Chromium driven by Selenium against a live
server with the tiny analyst. Upload the demo scan, wait for its job, see the 3D view drawn
(pixels in the root-order colours on the canvas), read the traits, ask a question and see
the answer stream in with the verifier's verdict.

Screenshots go to $ROOTSCOPE_WEB_SCREENSHOTS when it is set (docs/web/ was made so).
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import pytest
from web_helpers import DEMO

webdriver = pytest.importorskip("selenium.webdriver")


def chromium() -> tuple:
    for browser, driver in [("/usr/bin/chromium", "/usr/bin/chromedriver")]:
        if Path(browser).is_file() and Path(driver).is_file():
            return browser, driver
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not (browser and driver):
        pytest.skip("no chromium and chromedriver found (Debian: apt-get install chromium chromium-driver)")
    return browser, driver


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.service import Service

    binary, driver = chromium()
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1280,1100",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
    ):  # WebGL in software: no GPU
        opts.add_argument(arg)
    d = webdriver.Chrome(service=Service(driver), options=opts)
    yield d
    d.quit()


def coloured_share(png: bytes, rgb: tuple, tol: int = 40) -> float:
    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return float((np.abs(a - np.array(rgb)).max(axis=2) <= tol).mean())


def test_upload_view_traits_and_chat_in_chromium(browser, live):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    server, pid = live
    shots = os.environ.get("ROOTSCOPE_WEB_SCREENSHOTS")
    wait = WebDriverWait(browser, 120, poll_frequency=0.1)
    browser.get(server.url + "/")
    browser.find_element(By.ID, "files").send_keys(str(DEMO))
    before = len(browser.find_elements(By.CSS_SELECTOR, "#jobs tbody tr"))
    browser.find_element(By.ID, "upload").click()
    wait.until(lambda d: len(d.find_elements(By.CSS_SELECTOR, "#jobs tbody tr")) > before)
    row = browser.find_elements(By.CSS_SELECTOR, "#jobs tbody tr")[0]  # the new job, live by SSE
    link = wait.until(lambda d: row.find_elements(By.CSS_SELECTOR, "a.plant-link"))[0]
    wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "#plants tbody tr"))
    if shots:
        browser.save_screenshot(str(Path(shots) / "home.png"))
    link_text = link.text
    link.click()

    view = wait.until(lambda d: d.find_element(By.CSS_SELECTOR, "#view[data-ready='1']"))
    assert view.find_elements(By.TAG_NAME, "canvas")
    png = view.screenshot_as_png
    # the canvas is drawn: first-order brown, second-order orange and third-order blue pixels
    assert coloured_share(png, (0xE6, 0x55, 0x0D)) > 0.0005
    assert coloured_share(png, (0x31, 0x82, 0xBD)) > 0.0005
    assert coloured_share(png, (255, 255, 255), tol=3) < 0.995

    cells = {
        r.get_attribute("data-field"): r.find_elements(By.TAG_NAME, "td")[1].text
        for r in browser.find_elements(By.CSS_SELECTOR, "#traits tbody tr")
    }
    assert cells["root_count"] == "70" and cells["total_length"].startswith("1613")  # 1612.5 mm

    browser.find_element(By.ID, "question").send_keys("What is the total root length?")
    browser.find_element(By.ID, "ask").click()
    chat = browser.find_element(By.ID, "chat")
    wait.until(lambda d: chat.get_attribute("data-state") in ("done", "error"))
    assert chat.get_attribute("data-state") == "done", browser.find_element(By.ID, "verdict").text
    assert int(chat.get_attribute("data-pieces")) > 3  # the answer came in pieces
    answer = browser.find_element(By.ID, "answer").text
    assert "Evidence:" in answer and "Answer:" in answer
    assert browser.find_element(By.ID, "verdict").text.startswith("Verifier: ")
    cited = browser.find_elements(By.CSS_SELECTOR, "#citations li")
    if cited:
        assert browser.find_elements(By.CSS_SELECTOR, "#traits tr.cited") or all(
            "not in the evidence" in c.text for c in cited
        )
    if shots:
        browser.save_screenshot(str(Path(shots) / "plant.png"))
        browser.get(f"{server.url}/compare?ids={pid},{link_text}")
        browser.save_screenshot(str(Path(shots) / "compare.png"))
