"""The web page of ``wfw serve``, end to end: a real ``wfw serve`` with its worker, Debian's
chromium driven by Playwright (``.ci/run`` installs both). A user types the tenant's API key,
uploads the planar example, watches the job finish, and sees the verdict and the picture; a
false verdict shows its witness; the 3-D plot loads; a synthesis spec ends as a picture of its
design; the page asks nothing of any other host.

The page's helpers stay out of the API's contract (tests/service/test_service_contract.py holds
openapi/openapi.json); here: they answer only with the tenant's key.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from commands import ROOT

CHROMIUM = "/usr/bin/chromium"
IN_CI = os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")
KEY = "web-test-key-1"


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ModuleNotFoundError:
        return "the playwright package is not installed (the test extra)"
    if not (os.path.exists(CHROMIUM) or shutil.which("chromium")):
        return f"no chromium at {CHROMIUM} (Debian: apt-get install -y chromium)"
    return None


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    why = _missing()
    if why is not None:
        if IN_CI:
            pytest.fail(f"{why}; CI=true, so this is an error, not a skip", pytrace=False)
        pytest.skip(why)
    data = tmp_path_factory.mktemp("web")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("WFW_")}
    env.update(WFW_DATA_DIR=str(data), WFW_API_KEYS=f"alice:{KEY},bob:other-key", WFW_PROGRESS_SECONDS="0.1",
               WFW_POLL_MAX_DELAY="0.1", PYTHONUNBUFFERED="1")  # fmt: skip
    with open(data / "serve.log", "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service", "serve", "--port", str(port), "--workers", "1"],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if urllib.request.urlopen(f"{url}/readyz", timeout=1).status == 200:
                break
        except (urllib.error.URLError, OSError):
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"wfw serve did not start:\n{(data / 'serve.log').read_text()[-4000:]}")
        time.sleep(0.2)
    yield url
    proc.send_signal(signal.SIGINT)  # stops the server and its worker
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


@pytest.fixture(scope="module")
def browser(server):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        # Chromium's sandbox needs user namespaces that a root CI container does not give.
        args = ["--no-sandbox"] if os.geteuid() == 0 else []
        b = p.chromium.launch(executable_path=CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium"), args=args)
        yield b
        b.close()


def open_page(browser, server):
    page = browser.new_page()
    elsewhere: list[str] = []
    page.on("request", lambda r: None if r.url.startswith((server, "blob:", "data:")) else elsewhere.append(r.url))
    page.goto(server + "/")
    return page, elsewhere


def submit(page, path: Path) -> None:
    page.set_input_files("#file", str(path))
    page.click("#submit-button")
    page.wait_for_selector("#submit-status:has-text('submitted')", timeout=30_000)


def picture_loaded(page) -> None:
    page.wait_for_function(
        "() => { const i = document.getElementById('picture'); return i && i.complete && i.naturalWidth > 200; }",
        timeout=120_000,
    )


def test_upload_the_planar_example_watch_it_finish_and_see_the_verdict_and_the_picture(browser, server):
    page, elsewhere = open_page(browser, server)
    page.wait_for_selector("#jobs-status:has-text('API key')")  # no key yet: the server asks for one
    page.fill("#key", KEY)
    page.dispatch_event("#key", "change")
    page.wait_for_selector("#jobs-status:has-text('no jobs yet')")
    submit(page, ROOT / "examples" / "planar-hp-0.1.yaml")
    # The job appears in the list, and the detail panel follows it to the end.
    page.wait_for_selector("#job-rows tr[data-state]")
    page.wait_for_selector("#detail-state:has-text('succeeded')", timeout=180_000)
    assert page.text_content("#verdict") == "verdict: true"
    assert page.locator("#job-rows tr[data-state='succeeded'] td.state").first.text_content() == "succeeded"
    picture_loaded(page)
    assert "over the workspace" in page.text_content("#picture-caption")
    # The 3-D plot: plotly.js from this server (inside the plotly package), not a CDN.
    page.click("#plot3d-button")
    page.wait_for_selector("#plot3d-status:has-text('drag to turn')", timeout=60_000)
    assert page.locator("#plot3d .main-svg").count() > 0
    assert elsewhere == []
    page.close()


def test_a_false_verdict_shows_its_witness_and_a_bad_file_its_error(browser, server):
    page, elsewhere = open_page(browser, server)
    page.fill("#key", KEY)
    submit(page, ROOT / "examples" / "planar-hp0.2.yaml")
    page.wait_for_selector("#detail-state:has-text('succeeded')", timeout=180_000)
    assert page.text_content("#verdict") == "verdict: false"
    witness = page.text_content("#detail-witness")
    assert "Witness: proven outside" in witness and "wrench not producible" in witness
    picture_loaded(page)

    page.set_input_files("#file", files=[{"name": "broken.yaml", "mimeType": "text/yaml", "buffer": b"robot: {kind: planar"}])
    page.click("#submit-button")
    page.wait_for_selector("#submit-status.error", timeout=30_000)
    assert "broken.yaml: not YAML or JSON" in page.text_content("#submit-status")
    bad = {"name": "bad.yaml", "mimeType": "text/yaml", "buffer": b"robot: {kind: planar}\n"}
    page.set_input_files("#file", files=[bad])
    page.click("#submit-button")
    page.wait_for_selector("#submit-status.error:has-text('bad.yaml')", timeout=30_000)
    assert "robot" in page.text_content("#submit-status")  # the error names the field
    assert elsewhere == []
    page.close()


def test_a_synthesis_spec_runs_to_a_design_shown_as_its_geometry(browser, server):
    page, elsewhere = open_page(browser, server)
    page.fill("#key", KEY)
    submit(page, ROOT / "examples" / "synthesis" / "point-mass-4.yaml")  # a spec: a synthesize job
    page.wait_for_selector("#detail-state:has-text('succeeded')", timeout=300_000)
    assert page.text_content("#verdict") == "certified design"
    assert "objective" in page.text_content("#detail-summary")
    picture_loaded(page)
    assert page.text_content("#picture-caption") == "the synthesized geometry"
    assert page.locator("#job-rows tr td:text-is('synthesize')").count() == 1
    assert elsewhere == []
    page.close()


def test_the_page_helpers_need_the_tenants_key_and_stay_out_of_the_schema(server):
    import json

    def get(path: str, key: str | None) -> int:
        req = urllib.request.Request(server + path, headers={"X-API-Key": key} if key else {})
        try:
            return urllib.request.urlopen(req, timeout=10).status
        except urllib.error.HTTPError as exc:
            return exc.code

    with urllib.request.urlopen(urllib.request.Request(server + "/v1/jobs", headers={"X-API-Key": KEY})) as r:
        job = json.load(r)["items"][0]["id"]
    assert get(f"/v1/web/jobs/{job}/picture", KEY) == 200
    png = urllib.request.Request(f"{server}/v1/web/jobs/{job}/picture?format=png", headers={"X-API-Key": KEY})
    with urllib.request.urlopen(png, timeout=60) as r:
        assert r.headers["Content-Type"] == "image/png" and r.read(8) == b"\x89PNG\r\n\x1a\n"
    assert get(f"/v1/web/jobs/{job}/picture?format=gif", KEY) == 422
    assert get(f"/v1/web/jobs/{job}/picture", None) == 401
    assert get(f"/v1/web/jobs/{job}/picture", "other-key") == 404  # bob's key: not bob's job
    assert get("/", None) == 200 and get("/web/app.js", None) == 200
    with urllib.request.urlopen(server + "/openapi.json") as r:
        paths = json.load(r)["paths"]
    assert not [p for p in paths if p == "/" or p.startswith(("/web", "/v1/web"))]


def test_a_long_job_shows_live_progress(browser, server, tmp_path):
    import json

    import yaml

    # cube8 s = 0.3 with +-3 mm tolerances: minutes of work, so the job is still running when it is
    # cancelled (at +-1 mm the verifier now ends in 2-3 s, before the bar could be seen to move).
    doc = yaml.safe_load((ROOT / "examples" / "cube8-s0.3.yaml").read_text())
    doc["robot"]["tolerance"] = {"anchors": 0.003, "attachments": 0.003}
    (tmp_path / "cube8-tolerant.yaml").write_text(yaml.safe_dump(doc))
    page, elsewhere = open_page(browser, server)
    page.fill("#key", KEY)
    submit(page, tmp_path / "cube8-tolerant.yaml")
    row = page.locator("#job-rows tr[data-state='running']").first
    row.locator("progress").wait_for(timeout=120_000)
    first = float(row.locator("progress").get_attribute("value"))
    page.wait_for_function(
        f"() => {{ const p = document.querySelector(\"#job-rows tr[data-state='running'] progress\");"
        f" return p && Number(p.value) > {first}; }}",
        timeout=120_000,
    )  # the bar moves on
    assert "boxes" in row.text_content()
    job = row.get_attribute("data-job")
    with urllib.request.urlopen(urllib.request.Request(f"{server}/v1/jobs/{job}", headers={"X-API-Key": KEY})) as r:
        assert json.load(r)["state"] == "running"  # else the job is too short to test cancelling
    req = urllib.request.Request(f"{server}/v1/jobs/{job}/cancel", method="POST", headers={"X-API-Key": KEY})
    with urllib.request.urlopen(req, timeout=30) as r:  # frees the worker
        assert json.load(r)["cancel_requested"] is True
    page.wait_for_selector(f"#job-rows tr[data-job='{job}'][data-state='cancelled']", timeout=60_000)
    assert elsewhere == []
    page.close()
