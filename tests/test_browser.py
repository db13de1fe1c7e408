"""JupyterLab in a real browser: `make lab`'s server, a notebook run in the lab's page, a widget
moved, and the robot in the meshcat frame (issue 27, item 6).

nbval (``make test``'s notebook half) runs the notebooks' kernels; it never opens JupyterLab, so it
cannot see a widget that does not render, a frame that stays white or a server that does not
start. This test starts the command line of ``make lab`` (``zipdpl.lab.lab_argv``, on 127.0.0.1
with a token, here on a free port) and drives headless Chromium through Playwright:

1. it opens notebooks/06 in the lab and runs all of it (*Run > Run All Cells*), in the fast mode
   (the kernel inherits ``ZIPDPL_FAST=1``); no cell may show a traceback or a failed check;
2. it runs the interactive trial of section 4 (zipper resistance, friction), sets ``F0`` to 12 N in
   the slider's box and runs it again: the printed outcome must follow the slider;
3. in the meshcat frame (the recording the notebook wrote under out/), the robot's nodes exist and
   are drawn: hiding them (the arm's and the gripper's geoms, from MuJoCo's own body tree) changes
   the frame's pixels.

Screenshots go to out/browser/. The notebook file on disk must be unchanged (the lab's autosave is
turned off in a private settings folder). Skipped, saying why, where Playwright or a Chromium is
missing: ``.ci/run`` installs Debian's ``chromium``; ``ZIPDPL_BROWSER`` names another binary.
"""

import io
import json
import os
import secrets
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from zipdpl.lab import ROOT, lab_argv

NOTEBOOK = "notebooks/06_simulator_and_demos.ipynb"
SHOTS = ROOT / "out" / "browser"
CHROMIUM_ARGS = [
    "--no-sandbox",  # root in a container
    "--use-angle=swiftshader",  # WebGL without a GPU (meshcat draws with three.js)
    "--enable-unsafe-swiftshader",
]


def find_browser() -> str | None:
    named = os.environ.get("ZIPDPL_BROWSER")
    if named:
        return named if Path(named).exists() else None
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """`make lab`'s server on a free port with a token; yields (base URL, token)."""
    tmp = tmp_path_factory.mktemp("lab")
    # the lab's settings, private to this test: no autosave (the committed notebook stays as it
    # is), and every cell in the page (JupyterLab 4 draws only the cells in view by default)
    for plugin, values in (
        ("docmanager-extension/plugin", {"autosave": False}),
        ("notebook-extension/tracker", {"windowingMode": "none"}),
        ("apputils-extension/notification", {"fetchNews": "false"}),  # no pop-up in the shots
    ):
        path = tmp / "settings" / "@jupyterlab" / f"{plugin}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))
    env = dict(
        os.environ,
        ZIPDPL_FAST="1",
        MUJOCO_GL="egl",
        JUPYTERLAB_SETTINGS_DIR=str(tmp / "settings"),
        JUPYTERLAB_WORKSPACES_DIR=str(tmp / "workspaces"),
        JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
        JUPYTER_DATA_DIR=str(tmp / "data"),
    )
    port, token = free_port(), secrets.token_hex(16)
    argv = lab_argv(port=port, token=token, browser=False)
    assert "--ip=127.0.0.1" in argv
    log = tmp / "lab.log"
    with open(log, "w") as out:
        server = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(240):
            assert server.poll() is None, f"the lab's server stopped:\n{log.read_text()[-3000:]}"
            try:
                urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                break
            except OSError:
                time.sleep(0.5)
        else:
            pytest.fail(f"the lab's server did not answer in 120 s:\n{log.read_text()[-3000:]}")
        # the token is asked for: without it the API refuses
        with pytest.raises(urllib.error.HTTPError, match="403"):
            urllib.request.urlopen(f"{base}/api/contents/notebooks", timeout=5)
        yield base, token
    finally:
        server.terminate()
        try:
            server.wait(20)
        except subprocess.TimeoutExpired:
            server.kill()


@pytest.fixture(scope="module")
def page(lab):
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="Playwright is not installed (pip install -r environment.txt)"
    )
    browser_path = find_browser()
    if browser_path is None:
        pytest.skip(
            "no Chromium found: install Debian's `chromium` (apt-get install chromium; .ci/run "
            "does), or set ZIPDPL_BROWSER to a Chromium or Chrome binary"
        )
    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_path, args=CHROMIUM_ARGS)
        pg = browser.new_page(viewport={"width": 1400, "height": 1000})
        pg.set_default_timeout(60_000)
        yield pg
        browser.close()


def _code_cells_done(pg) -> tuple[int, int, int]:
    """(code cells, cells with an execution count, cells still running) in the lab's notebook."""
    return tuple(
        pg.evaluate(
            """() => {
        const prompts = [...document.querySelectorAll('.jp-CodeCell .jp-InputPrompt')]
            .map(e => e.textContent.trim());
        return [prompts.length, prompts.filter(t => /\\[\\d+\\]/.test(t)).length,
                prompts.filter(t => t.includes('*')).length];
    }"""
        )
    )


def _png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.int16)


def test_a_notebook_runs_in_jupyterlab_its_widget_responds_and_meshcat_shows_the_robot(lab, page):
    base, token = lab
    before = (ROOT / NOTEBOOK).read_bytes()
    pg = page
    t0 = time.time()
    pg.goto(f"{base}/lab/tree/{NOTEBOOK}?token={token}")
    pg.wait_for_selector(".jp-Notebook .jp-CodeCell")
    pg.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=120_000)
    n_code = sum(c["cell_type"] == "code" for c in json.loads(before)["cells"])
    deadline = time.time() + 120  # the lab draws a long notebook's cells in batches
    while _code_cells_done(pg)[0] != n_code:
        if time.time() > deadline:
            pg.screenshot(path=str(SHOTS / "lab_failed.png"))
            pytest.fail(f"the lab shows {_code_cells_done(pg)[0]} of the {n_code} code cells")
        time.sleep(1)

    # 1. Run > Run All Cells, and wait until every code cell has its execution count
    pg.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    pg.get_by_text("Run All Cells", exact=True).click()
    deadline = time.time() + 600
    while time.time() < deadline:
        total, done, running = _code_cells_done(pg)
        if done == total and running == 0:
            break
        time.sleep(1)
    else:
        pytest.fail(f"the notebook did not finish in 600 s: {done} of {total} cells ran")
    ran_s = time.time() - t0
    texts = pg.locator(".jp-OutputArea-output").all_inner_texts()
    bad = [t for t in texts if "Traceback" in t or "[FAIL]" in t]
    assert not bad, f"a cell failed in the lab: {bad[0][:500]}"
    pg.screenshot(path=str(SHOTS / "lab_after_run_all.png"))

    # 2. the interactive expert trial: run it, set F0 = 12 N, run it again
    box = pg.locator(".widget-interact", has=pg.get_by_text("F0 (N)")).first
    box.scroll_into_view_if_needed()
    button = box.get_by_role("button", name="Run Interact")
    printed = box.locator(".widget-output")

    def run_and_read(expected: str) -> str:
        button.click()
        deadline = time.time() + 120
        while expected not in printed.inner_text():
            if time.time() > deadline:
                box.screenshot(path=str(SHOTS / "widget_failed.png"))
                pytest.fail(f"the trial printed {printed.inner_text()!r}, not {expected!r}")
            time.sleep(0.5)
        return printed.inner_text()

    first = run_and_read("F0 3 N")
    handle = box.locator(".noUi-handle").nth(0)  # F0's slider (the sliders in order)
    handle.focus()
    pg.keyboard.press("End")  # the slider to its end, 12 N, as a learner's keyboard moves it
    pg.wait_for_function(
        "(el) => el.innerText.trim() === '12.00'",
        arg=box.locator(".widget-readout").nth(0).element_handle(),
    )
    second = run_and_read("F0 12 N")
    assert "F0 3 N" not in second and first != second, (first, second)
    assert len(second) < 1000, f"the widget printed {len(second)} characters: {second[:300]!r}"
    load = [float(t.split("load mean ")[1].split(" N")[0]) for t in (first, second)]
    assert load[1] > load[0] + 1.0, f"four times the resistance, yet the load {load}"
    box.screenshot(path=str(SHOTS / "widget_f0_12.png"))

    # 3. the meshcat frame: the robot's nodes are there and drawn
    frame_el = pg.locator("iframe[src*='episode_iii.html']").first
    frame_el.scroll_into_view_if_needed()
    frame = frame_el.element_handle().content_frame()
    frame.wait_for_function("() => window.viewer && window.viewer.scene_tree", timeout=60_000)
    robot = _robot_nodes()
    present = frame.evaluate(
        """(paths) => paths.filter(p => {
            const node = window.viewer.scene_tree.find(p.split('/').filter(s => s));
            return node.object.children.length > 0;
        })""",
        robot,
    )
    assert sorted(present) == sorted(robot), (
        f"robot nodes missing in meshcat: {set(robot) - set(present)}"
    )
    time.sleep(2)  # let three.js draw the scene

    def shot(visible: bool) -> np.ndarray:
        frame.evaluate(
            """([paths, v]) => { for (const p of paths) window.viewer.handle_command(
                {type: 'set_property', path: p, property: 'visible', value: v});
                window.viewer.set_dirty(); }""",
            [robot, visible],
        )
        time.sleep(1.5)
        return _png(frame_el.screenshot())

    with_robot, without = shot(True), shot(False)
    shot(True)
    frame_el.screenshot(path=str(SHOTS / "meshcat_frame.png"))
    changed = (np.abs(with_robot - without).sum(-1) > 40).mean()
    assert with_robot.std() > 5, "the meshcat frame is blank"
    assert changed > 0.01, f"hiding the robot changed {changed:.2%} of the frame: it is not drawn"
    print(
        f"\nthe lab ran {NOTEBOOK} ({n_code} code cells) in {ran_s:.0f} s; the robot covers "
        f"{changed:.1%} of the meshcat frame; screenshots in {SHOTS.relative_to(ROOT)}/"
    )
    assert (ROOT / NOTEBOOK).read_bytes() == before, "the lab changed the notebook on disk"


def _robot_nodes() -> list[str]:
    """meshcat paths of the arm's and the gripper's visible geoms (zipdpl/sim/viewer.py names a
    geom ``/meshcat/zipdpl/geom{i}``): the geoms of the bodies below ``iiwa_base``."""
    from zipdpl.sim import UnzipEnv

    env = UnzipEnv()
    m = env.model
    base = m.body("iiwa_base").id
    below = {base}
    for b in range(m.nbody):  # MuJoCo orders bodies parents first
        if m.body_parentid[b] in below and b != 0:
            below.add(b)
    geoms = [
        g
        for g in range(m.ngeom)
        if m.geom_bodyid[g] in below and m.geom_rgba[g, 3] > 0 and m.geom_group[g] < 3
    ]
    env.close()
    return [f"/meshcat/zipdpl/geom{g}" for g in geoms]


def test_a_missing_browser_is_found_missing(monkeypatch):
    """ZIPDPL_BROWSER names the binary; one that is not there means no browser (the test above
    then skips, saying how to install one), not a crash inside Playwright."""
    monkeypatch.setenv("ZIPDPL_BROWSER", "/nonexistent/chromium")
    assert find_browser() is None
    monkeypatch.setenv("ZIPDPL_BROWSER", shutil.which("sh"))
    assert find_browser() == shutil.which("sh")
