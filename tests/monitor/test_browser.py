"""The monitor page in headless Chromium: a paced demo run watched, tuned and listened to, then replayed.

The tests of the live run share one run (20 s of audio at real-time pace) and one page, in file order.
"""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import pytest

from tests.conftest import ROOT
from tests.monitor.conftest import Served

CURRENT_IDS = "[...document.querySelectorAll('#sources tbody tr:not(.gone)')].map(r => Number(r.dataset.id))"


def fetch_status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def api_get(page, path: str) -> dict:
    return page.evaluate(f"fetch('{path}', {{headers: {{'X-Flowears-Token': '{page.url.split('token=')[1]}'}}}})"
                         f".then(r => r.json())")


@pytest.fixture(scope="module")
def live_page(chromium, live_run, screenshots):
    page = chromium.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(live_run.url)
    page.errors = errors
    yield page
    assert not errors, errors
    page.close()


def test_the_page_shows_the_tracks_within_2_s_of_start_and_follows_them(live_run, live_page, screenshots):
    page = live_page
    page.wait_for_function(f"window.flowears.drawn.azimuth.length > 0 && {CURRENT_IDS}.length > 0", timeout=5000)
    # the run's own clock (its first frame is 0): the first track is at 0.35 s of the demo
    shown_at = page.evaluate("window.flowears.firstTrack")
    assert shown_at < 2.0, f"tracks first shown when the run had run {shown_at:.2f} s"
    now = page.evaluate("window.flowears.state.now")
    time.sleep(1.0)
    later = page.evaluate("window.flowears.state.now")
    assert later - now > 0.6, (now, later)     # a paced run: the page follows the audio's clock
    page.wait_for_function(f"{CURRENT_IDS}.length >= 2", timeout=3000)   # both talkers of the demo
    assert page.evaluate("window.flowears.drawn.elevation.length") >= 2
    assert page.evaluate("window.flowears.state.frames.length") > 50
    page.screenshot(path=str(screenshots / "live.png"))


def test_hiding_a_source_hides_it(live_page, screenshots):
    page = live_page
    ids = page.evaluate(CURRENT_IDS)
    hidden, kept = ids[0], ids[1]
    page.locator(f'#sources tr[data-id="{hidden}"] input.show').uncheck()
    page.wait_for_function(f"!window.flowears.drawn.azimuth.includes({hidden})", timeout=2000)
    drawn = page.evaluate("({az: window.flowears.drawn.azimuth, el: window.flowears.drawn.elevation})")
    sphere = page.evaluate("window.flowears.sphere.drawn.tracks")
    assert hidden not in drawn["az"] and hidden not in drawn["el"] and hidden not in sphere
    assert kept in drawn["az"] and kept in drawn["el"]
    page.screenshot(path=str(screenshots / "hidden.png"))
    page.locator(f'#sources tr[data-id="{hidden}"] input.show').check()
    page.wait_for_function(f"window.flowears.drawn.azimuth.includes({hidden})", timeout=2000)


def test_the_audio_of_a_source_decodes_in_the_browser(live_page):
    page = live_page
    source = page.evaluate(CURRENT_IDS)[0]
    button = page.locator(f'#sources tr[data-id="{source}"] button[data-stream="postfiltered"]')
    button.click()
    # half a second of the post-filtered source, decoded from the WAV chunks by the browser
    page.wait_for_function("window.flowears.audio.samples >= 24000", timeout=5000)
    audio = page.evaluate("window.flowears.audio")
    assert audio["rate"] == 48000 and audio["chunks"] >= 2
    rms = (audio["sumsq"] / audio["samples"]) ** 0.5
    assert 1e-4 < rms < 1.0, rms                  # a talker, not silence, not garbage
    assert "on" in button.get_attribute("class")
    button.click()                                # stop listening
    assert page.locator("#listening").text_content() == ""


def test_a_parameter_change_from_the_page_reaches_the_block(live_page):
    page = live_page
    field = page.locator('#params input[data-block="loc"][data-param="e_t"]')
    field.fill("0.002")
    field.press("Enter")
    page.wait_for_function("document.getElementById('param-message').textContent.includes('loc.e_t = 0.002')",
                           timeout=3000)
    # the block holds the value (its detection group too), and the log says at which frame it came in
    page.wait_for_function("document.querySelectorAll('#tuning-log li').length >= 1", timeout=3000)
    params = api_get(page, "api/params")
    assert params["values"]["loc"]["e_t"] == 0.002
    (entry,) = [e for e in params["log"] if e["param"] == "e_t"]
    assert entry["block"] == "loc" and entry["previous"] == 0.0015 and entry["frame"] > 0
    assert "loc.e_t 0.0015 \u2192 0.002" in page.locator("#tuning-log li").first.text_content()


def test_a_bad_value_is_refused_with_the_checks_message(live_page):
    page = live_page
    field = page.locator('#params input[data-block="sep"][data-param="j1_weight"]')
    field.fill("10")
    field.press("Enter")
    message = page.locator("#param-message")
    page.wait_for_function("document.getElementById('param-message').classList.contains('bad')", timeout=3000)
    assert message.text_content() == ("sep: parameter 'j1_weight' times mu must be at most 0.375, or the "
                                      "decorrelation step is unstable; got 10 x 0.05 = 0.5")
    assert "bad" in field.get_attribute("class")
    field = page.locator('#params input[data-block="loc"][data-param="e_t"]')
    field.fill("-1")
    field.press("Enter")
    page.wait_for_function("document.getElementById('param-message').textContent.includes('must be > 0')",
                           timeout=3000)
    values = api_get(page, "api/params")["values"]
    assert values["sep"]["j1_weight"] == 1.0 and values["loc"]["e_t"] == 0.002


def test_an_overlay_is_loaded_whole_or_not_at_all_and_saved_from_the_page(live_page):
    page = live_page
    bad = b"flowears: 1\nset:\n  post.g_min: 0.25\n  sep.j1_weight: 10\n"
    page.set_input_files("#load", files=[{"name": "bad.yaml", "mimeType": "application/x-yaml", "buffer": bad}])
    page.wait_for_function("document.getElementById('param-message').textContent.includes('times mu must be')",
                           timeout=3000)
    assert api_get(page, "api/params")["values"]["post"]["g_min"] == 0.3     # nothing of it applied
    good = b"flowears: 1\nset:\n  post.g_min: 0.25\n"
    page.set_input_files("#load", files=[{"name": "good.yaml", "mimeType": "application/x-yaml", "buffer": good}])
    page.wait_for_function("document.getElementById('param-message').textContent.includes('overlay good.yaml')",
                           timeout=3000)
    page.wait_for_function("document.querySelectorAll('#tuning-log li').length >= 2", timeout=3000)
    assert api_get(page, "api/params")["values"]["post"]["g_min"] == 0.25
    with page.expect_download() as download:
        page.locator("#save").click()
    saved = open(download.value.path()).read()
    assert "loc.e_t: 0.002" in saved and "post.g_min: 0.25" in saved


def test_a_request_without_the_token_is_refused(live_run):
    base = live_run.base
    assert fetch_status(base + "/") == 401
    assert fetch_status(base + "/static/monitor.js") == 401
    assert fetch_status(base + "/ws") == 401
    assert fetch_status(base + "/api/info?token=not-the-token") == 403
    request = urllib.request.Request(base + "/api/tune", data=b'{"block": "loc", "param": "e_t", "value": 1}',
                                     method="POST")
    try:
        urllib.request.urlopen(request, timeout=10)
        status = 200
    except urllib.error.HTTPError as exc:
        status = exc.code
    assert status == 401
    assert fetch_status(live_run.url) == 200


def test_the_change_is_in_run_json_and_the_replay_shows_the_same_tracks(chromium, live_run, live_page, screenshots):
    assert live_run.wait(90) == 0, "".join(live_run.lines)
    live_page.wait_for_function("document.getElementById('mode').textContent === 'complete'", timeout=5000)
    info = json.loads((live_run.out / "run.json").read_text())
    assert info["status"] == "complete"
    e_t, g_min = info["tuning"]
    assert (e_t["block"], e_t["param"], e_t["value"], e_t["previous"]) == ("loc", "e_t", 0.002, 0.0015)
    assert (g_min["block"], g_min["param"], g_min["value"], g_min["previous"]) == ("post", "g_min", 0.25, 0.3)
    assert 0 < e_t["frame"] < g_min["frame"] and 0 < e_t["t"] < g_min["t"]

    truth: dict[int, dict] = {}
    for line in (live_run.out / "tracks.jsonl").read_text().splitlines():
        obj = json.loads(line)
        truth[obj["frame"]] = obj
    replay = Served(["monitor", str(live_run.out), "--port", "127.0.0.1:0"], ROOT)
    try:
        page = chromium.new_page(viewport={"width": 1280, "height": 900})
        page.goto(replay.url)
        page.wait_for_function("window.flowears.drawn.azimuth.length > 0", timeout=5000)
        assert page.locator("#mode").text_content() == "replay"
        frames = page.evaluate("window.flowears.state.frames.map(f => [f[0], f[2].map(s => s[0])])")
        assert len(frames) == len(truth)
        assert all(ids == [s["id"] for s in truth[f]["sources"]] for f, ids in frames)
        # the slider at 5 s: the list shows the sources of that frame, at their directions
        page.locator("#slider").fill("5")
        frame = max(f for f, obj in truth.items() if obj["t"] <= 5.0)
        page.wait_for_function("Math.abs(window.flowears.state.now - 5) < 0.02", timeout=2000)
        page.wait_for_timeout(200)
        for s in truth[frame]["sources"]:
            row = page.locator(f'#sources tr[data-id="{s["id"]}"]')
            assert row.locator(".az").text_content() == f"{s['azimuth']:.1f}\u00b0"
            assert row.locator(".el").text_content() == f"{s['elevation']:.1f}\u00b0"
        assert "loc.e_t 0.0015 \u2192 0.002" in page.locator("#tuning-log li").first.text_content()
        page.screenshot(path=str(screenshots / "replay.png"))
        overlay = page.evaluate(f"fetch('api/overlay', {{headers: {{'X-Flowears-Token': "
                                f"'{replay.url.split('token=')[1]}'}}}}).then(r => r.text())")
        assert "loc.e_t: 0.002" in overlay and "post.g_min: 0.25" in overlay
        page.close()
    finally:
        replay.stop()
