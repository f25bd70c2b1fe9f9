"""The viewer's page in a real browser: headless Chromium (Debian's ``chromium`` + ``chromium-driver``) through
WebDriver (``selenium``). One server and one browser for the module, the tiny dataset.

Where the browser is not installed these tests are skipped with a message naming the install command (and a
warning, so the skip is never silent); CI installs it (``.ci/run``).
"""

from __future__ import annotations

import threading
import warnings

import jax
import numpy as np
import pytest

from vlnjax.env import metrics as metrics_lib
from tests import viewerlib
from vlnjax.viewer import browser
from vlnjax.viewer import scene
from vlnjax.viewer import server as server_lib

_MISSING = browser.missing()
if _MISSING:
    warnings.warn(f"tests/test_viewer_browser.py SKIPPED: {_MISSING}", UserWarning)
    pytest.skip(_MISSING, allow_module_level=True)

SPLIT = "val_seen"
EPISODE_METRICS = jax.jit(metrics_lib.episode_metrics)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    row = 1  # its replay: a detour to a neighbour and back, a turn on the spot, then the shortest path
    app, ds, results, iid, _ = viewerlib.results_app(tmp_path_factory.mktemp("viewer_browser"), SPLIT, row)
    srv = viewerlib.serve(app)
    warm = threading.Thread(target=app.warm, args=("tiny",), daemon=True)
    warm.start()  # compile the renderer and the metrics while the browser starts
    driver = browser.start(1500, 1000)
    warm.join()
    driver.set_script_timeout(60)
    yield {"driver": driver, "url": server_lib.url_of(srv), "ds": ds, "results": results, "iid": iid, "row": row,
           "app": app}
    driver.quit()
    srv.shutdown()
    srv.server_close()


def _open(p, hash_: str):
    d = p["driver"]
    d.get_log("browser")  # drain: each test reads only its own page's console
    d.get("about:blank")
    d.get(p["url"] + "#" + hash_)
    return d


def _js(d, script):
    return d.execute_script("return " + script)


def _severe(d):
    return [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]


def test_page_loads_without_console_errors(page):
    d = _open(page, f"dataset=tiny&split={SPLIT}&episode=48_0&mode=walk")
    browser.wait_views(d)
    assert _js(d, "document.getElementById('error').hidden")
    assert _js(d, "document.getElementById('fpv').naturalWidth") == 160
    assert _js(d, "document.getElementById('pano').naturalWidth") == 12 * 120
    assert _severe(d) == []


def test_map_has_one_circle_per_viewpoint(page):
    d = _open(page, f"dataset=tiny&split={SPLIT}&episode=48_0&mode=walk")
    browser.wait_views(d)
    ds = page["ds"]
    h = int(ds.data.split(SPLIT).episodes.house[0])
    n = scene.num_viewpoints(ds.data.houses, h)
    assert _js(d, "document.querySelectorAll('#g-vps circle.vp').length") == n
    ids = _js(d, "[...document.querySelectorAll('#g-vps circle.vp')].map(c => c.dataset.id)")
    assert ids == ds.data.scans.viewpoint_ids[h][:n]
    rooms = int(ds.data.houses.room_mask[h].sum())
    assert _js(d, "document.querySelectorAll('#g-rooms rect').length") == rooms
    assert _js(d, "document.querySelectorAll('#g-labels text').length") == rooms
    assert _js(d, "!!document.getElementById('success-circle') && !!document.getElementById('ref-path')")
    # hover shows the viewpoint's id and room
    d.execute_script("document.querySelector('#g-vps circle.vp[data-node=\"3\"]').dispatchEvent("
                     "new MouseEvent('mouseenter', {clientX: 10, clientY: 10}))")
    hover = _js(d, "document.getElementById('hover').textContent")
    assert hover == f"{ds.data.scans.viewpoint_ids[h][3]} · {scene.room_name_of(ds.data.houses, h, 3) or 'unknown room'}"


def _state(d):
    return _js(d, "({node: Number(document.getElementById('pose').dataset.node), "
                  "heading: Number(document.getElementById('pose').dataset.heading), "
                  "hash: document.getElementById('fpv').dataset.hash, "
                  "ne: Number(document.getElementById('metric-NE').dataset.value)})")


def _wait_node(d, node):
    browser.wait_for(d, f"Number(document.getElementById('pose').dataset.node) === {node} && "
                        f"document.getElementById('metric-NE').dataset.value !== ''")
    browser.wait_views(d)


def test_clicking_a_neighbour_moves_the_agent(page):
    ds = page["ds"]
    sp = ds.data.split(SPLIT)
    row = 0
    d = _open(page, f"dataset=tiny&split={SPLIT}&episode={sp.instr_ids[row]}&mode=walk")
    browser.wait_views(d)
    h = int(sp.episodes.house[row])
    ref = [int(v) for v in np.asarray(sp.episodes.path[row])[: int(sp.episodes.path_len[row])]]
    before = _state(d)
    assert before["node"] == ref[0]
    dist = ds.data.houses.dist[h]
    padded = np.asarray(sp.episodes.path[row])

    def official_ne(walk):
        pad = np.array(walk + [walk[-1]] * (8 - len(walk)))
        return float(EPISODE_METRICS(dist, pad, len(walk), padded, len(ref))["NE"])

    assert before["ne"] == pytest.approx(official_ne([ref[0]]), abs=1e-3)
    # on the map: the next viewpoint of the reference path (a neighbour of the start)
    d.find_element("css selector", f"#g-vps circle.vp.nbr[data-node='{ref[1]}']").click()
    _wait_node(d, ref[1])
    after = _state(d)
    assert after["hash"] != before["hash"]
    assert after["ne"] == pytest.approx(official_ne(ref[:2]), abs=1e-3)
    assert after["ne"] != pytest.approx(before["ne"], abs=1e-3)
    assert _js(d, "document.getElementById('agent-dot').dataset.node") == str(ref[1])
    # in the first-person view: turn with the keyboard until a neighbour is marked in view, then click it
    for _ in range(12):
        if _js(d, "document.querySelectorAll('#fpv-marks .mark').length"):
            break
        h0 = _state(d)["hash"]
        d.find_element("tag name", "body").send_keys("\ue014")  # ArrowRight: turn 30 deg
        browser.wait_for(d, f"document.getElementById('fpv').dataset.hash !== '{h0}'")
        browser.wait_views(d)
    mark = d.find_element("css selector", "#fpv-marks .mark")
    target = int(mark.get_attribute("data-node"))
    h1 = _state(d)["hash"]
    mark.click()
    _wait_node(d, target)
    walked = _state(d)
    assert walked["hash"] != h1
    assert walked["ne"] == pytest.approx(official_ne(ref[:2] + [target]), abs=1e-3)
    assert _severe(d) == []


def _step_through(d, n: int) -> list[str]:
    """The viewpoint id shown at each of the first n replay steps, pressing "next" in between."""
    seen = []
    for i in range(n):
        browser.wait_for(d, f"document.getElementById('step-index').dataset.step === '{i}'")
        browser.wait_views(d)
        seen.append(_js(d, "document.getElementById('pose').dataset.id"))
        d.find_element("id", "step-next").click()
    return seen


def test_replay_visits_the_results_files_viewpoints_in_order(page):
    iid = page["iid"]
    d = _open(page, f"dataset=tiny&split={SPLIT}&episode={iid}&mode=replay&source=results")
    browser.wait_views(d)
    want = [vp for vp, _, _ in page["results"][iid]]
    assert _js(d, "Number(document.getElementById('slider').max)") == len(want) - 1
    assert _step_through(d, len(want)) == want
    heading = _js(d, "Number(document.getElementById('pose').dataset.heading)")
    assert heading == pytest.approx(page["results"][iid][-1][1] % (2 * np.pi), abs=1e-3)
    assert _js(d, "document.getElementById('metric-SR').dataset.value") == "1"
    assert _severe(d) == []


def test_bad_episode_id_shows_an_error(page):
    d = _open(page, f"dataset=tiny&split={SPLIT}&episode=no_such_episode&mode=walk")
    browser.wait_for(d, "!document.getElementById('error').hidden")
    msg = _js(d, "document.getElementById('error').textContent")
    assert "unknown episode 'no_such_episode'" in msg
    assert d.find_element("id", "error").is_displayed()


def test_export_is_a_self_contained_replay(page, tmp_path):
    """--export's HTML opens from disk (file://, no server) and replays the same viewpoints; the GIF has a frame per
    step; the MP4 is written exactly when ffmpeg is installed."""
    import shutil

    from PIL import Image

    from vlnjax.viewer import export

    iid, ds = page["iid"], page["ds"]
    paths = export.export_episode(page["app"], ds, SPLIT, page["row"], "results", False, tmp_path / "out")
    want = [vp for vp, _, _ in page["results"][iid]]
    html = paths["html"].read_text()
    for ref in ('src="/', "src='/", 'href="/', 'src="http', 'href="http', "url(http", "@import"):
        assert ref not in html, ref
    assert "window.VLNJAX_BUNDLE" in html and html.count("data:image/png;base64,") == 3 * len(want)
    with Image.open(paths["gif"]) as gif:
        assert gif.n_frames == len(want) == paths["steps"]
    if shutil.which("ffmpeg"):
        assert paths["mp4"] is not None and paths["mp4"].stat().st_size > 1000
    else:
        assert paths["mp4"] is None and "ffmpeg is not installed" in paths["note"]
    d = page["driver"]
    d.get_log("browser")
    d.get("about:blank")
    d.get(paths["html"].as_uri())
    browser.wait_views(d)
    assert _step_through(d, len(want)) == want
    assert _severe(d) == []
