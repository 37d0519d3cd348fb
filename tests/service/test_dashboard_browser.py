"""The dashboard in a real browser: Playwright driving Debian's chromium-headless-shell
against a real `tessera serve` with a real worker rendering the example scene.

Screenshots go to a temporary folder of their own (printed; `$TESSERA_SCREENSHOTS` names
another), outside pytest's tmp_path, which later runs prune. The test
skips only when the browser or Playwright is missing outside CI; in CI (`CI` set) it
fails instead, so it cannot pass there without running.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from farmtest import REPO, FarmServer, real_renderer_problem

CHROMIUM = os.environ.get("TESSERA_CHROMIUM") or shutil.which("chromium-headless-shell") or \
    "/usr/bin/chromium-headless-shell"
EXAMPLE = REPO / "examples" / "cornell_box.usda"
SMALL = {"resolution": [64, 48], "samples": 4}

pytestmark = pytest.mark.slow


def _missing(why: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{why} (CI must run the browser tests: make system installs chromium-headless-shell)")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("playwright is not installed")
    if not Path(CHROMIUM).exists():
        _missing(f"no {CHROMIUM}")
    problem = real_renderer_problem()
    if problem:
        pytest.fail(problem)
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        yield chromium
        chromium.close()


@pytest.fixture
def farm(tmp_path: Path) -> Iterator[FarmServer]:
    server = FarmServer(data_dir=tmp_path / "data", render_command=None, lease_seconds=30, heartbeat=1).start()
    yield server
    server.close()


def _token(farm: FarmServer, name: str, role: str) -> str:
    with farm.api() as api:
        return api.post("/api/v1/tokens", json={"name": name, "role": role}).raise_for_status().json()["token"]


def _table_cells(page, rows: str) -> list[list[str]]:  # type: ignore[no-untyped-def]
    """Every row's cell texts, read in one evaluation: the page re-renders its tables as it
    polls, so reading row by row can meet a row that has just been replaced."""
    return page.eval_on_selector_all(rows, "trs => trs.map(tr => [...tr.cells].map(td => td.innerText))")


def _wait(predicate, timeout: float = 120.0, what: str = "") -> None:  # type: ignore[no-untyped-def]
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_wrangler_runs_the_farm_from_the_dashboard(browser, farm: FarmServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    shots = Path(os.environ.get("TESSERA_SCREENSHOTS") or tempfile.mkdtemp(prefix="tessera-dashboard-"))
    shots.mkdir(parents=True, exist_ok=True)
    print(f"screenshots in {shots}")
    wrangler = _token(farm, "night-shift", "wrangler")
    alice = _token(farm, "alice", "submitter")
    good = farm.upload({"name": "cornell-beauty", "frames": "1-2", "overrides": SMALL}, EXAMPLE, token=alice).json()
    bad = farm.upload({"name": "bad-camera", "frames": "1", "max_retries": 1,
                       "overrides": {**SMALL, "camera": "/World/NoSuchCamera"}}, EXAMPLE, token=alice).json()
    farm.start_worker("render-node-1")
    assert farm.wait_job(good["id"], timeout=300)["state"] == "completed"
    assert farm.wait_job(bad["id"], timeout=300)["state"] == "failed"

    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    page.goto(farm.url + "/")
    page.wait_for_selector("#login:not([hidden])")
    page.screenshot(path=str(shots / "01-login.png"))
    page.fill("#token", wrangler)
    page.click("#login button[type=submit]")
    page.wait_for_selector(f'#jobs tr[data-job="{good["id"]}"]')

    # A session, not a token in the page: an HttpOnly cookie that survives a reload.
    cookies = {c["name"]: c for c in context.cookies()}
    assert cookies["tessera_session"]["httpOnly"] and cookies["tessera_session"]["sameSite"] == "Strict"
    assert "tessera_session" not in page.evaluate("document.cookie")
    assert wrangler not in page.content()
    page.reload()
    page.wait_for_selector(f'#jobs tr[data-job="{good["id"]}"]')
    assert page.inner_text("#who") == "night-shift (wrangler)"
    # The event stream opens with the cookie (EventSource sends no headers of its own).
    assert page.evaluate("new Promise(r => { const s = new EventSource('/api/v1/events'); "
                         "s.onopen = () => { s.close(); r(true); }; s.onerror = () => { s.close(); r(false); }; })")
    # CSRF: a change through the cookie without the header is refused.
    status = page.evaluate(f"fetch('/api/v1/jobs/{bad['id']}/retry', {{method: 'POST'}}).then(r => r.status)")
    assert status == 403

    # Filters and search.
    page.fill("#f-name", "bad-")
    _wait(lambda: page.locator("#jobs tr").count() == 1, 20, "the search to leave one job")
    assert page.locator("#jobs tr").first.get_attribute("data-job") == bad["id"]
    page.fill("#f-name", "")
    page.select_option("#f-state", "completed")
    _wait(lambda: page.locator("#jobs tr").count() == 1
          and page.locator("#jobs tr").first.get_attribute("data-job") == good["id"], 20, "the state filter")
    page.select_option("#f-state", "")

    # A completed job: details, only Delete among the job buttons, tasks with their
    # worker's name and real attempt counts, previews that are the renderer's.
    page.click(f'#jobs tr[data-job="{good["id"]}"]')
    page.wait_for_selector("#job:not([hidden]) #tasks tr")
    page.wait_for_selector("#previews img")
    _wait(lambda: page.evaluate("[...document.querySelectorAll('#previews img')].every(i => i.complete "
                                "&& i.naturalWidth > 0)") and page.locator("#previews img").count() == 2, 60,
          "the previews to load")
    assert page.evaluate("document.querySelector('#previews img').naturalWidth") == 64
    assert page.locator("#job-actions button").all_inner_texts() == ["Archive", "Delete"]
    assert page.locator("#job-edit").is_hidden()  # no priority or pool for a finished job
    rows = _table_cells(page, "#tasks tr")
    assert len(rows) == 2
    for cells in rows:
        assert cells[3] == "completed" and cells[4] == "1" and cells[5] == "render-node-1", cells
    page.screenshot(path=str(shots / "02-completed-job.png"), full_page=True)

    # Requeue a completed frame from its preview: rendered again, the job completes again.
    page.locator("#previews figure").first.locator("button", has_text="Re-render").click()
    _wait(lambda: farm.job(good["id"])["state"] != "completed" or
          any(t["runs"] == 2 for t in farm.tasks(good["id"])), 30, "the requeue")
    assert farm.wait_job(good["id"], timeout=300)["state"] == "completed"

    # The failed job: Retry and Delete only, and an error summary a wrangler can read.
    page.click(f'#jobs tr[data-job="{bad["id"]}"]')
    page.wait_for_selector("#job-errors tr td.error-text")
    _wait(lambda: page.locator("#job-actions button").all_inner_texts()
          == ["Retry failed", "Archive", "Delete"], 20, "the failed job's buttons")
    summary = page.inner_text("#job-errors")
    assert "NoSuchCamera" in summary, summary
    for leak in ("Traceback", str(farm.data_dir), "/workers/", ".py\""):
        assert leak not in summary, summary
    # As many runs as failed attempts: 2 while a stage's own error is retried, 1 once it
    # fails at once (issue 16's other half).
    with farm.api() as api:
        (group,) = api.get(f"/api/v1/jobs/{bad['id']}/errors").json()
    task_cells = _table_cells(page, "#tasks tr")[0]
    assert task_cells[3] == "failed" and task_cells[4] == str(group["count"]) and task_cells[5] == "render-node-1", \
        task_cells
    assert "Traceback" not in task_cells[8]
    page.screenshot(path=str(shots / "03-failed-job.png"), full_page=True)
    # Archive it: it leaves the list, and comes back with the archived filter.
    page.locator("#job-actions button", has_text="Archive").click()
    _wait(lambda: page.locator(f'#jobs tr[data-job="{bad["id"]}"]').count() == 0, 20, "the archived job to go")
    page.select_option("#f-archived", "true")
    page.wait_for_selector(f'#jobs tr[data-job="{bad["id"]}"]')
    assert page.locator("#jobs tr").count() == 1
    page.select_option("#f-archived", "false")

    # Workers: host CPU and memory, drain from the page.
    page.click('#tabs button[data-view="workers"]')
    row = page.locator('#workers tr[data-worker="render-node-1"]')
    row.wait_for()
    _wait(lambda: "GB" in row.inner_text(), 60, "the worker's memory")
    page.screenshot(path=str(shots / "04-workers.png"), full_page=True)
    assert row.locator("button").all_inner_texts() == ["Drain", "Disable now"]
    row.locator("button", has_text="Drain").click()
    _wait(lambda: "drained" in row.inner_text(), 20, "the drain")

    # A queued job while the farm is drained: Pause and Cancel, priority and pool editing.
    live = farm.upload({"name": "waiting", "frames": "1", "overrides": SMALL}, EXAMPLE, token=alice).json()
    page.click('#tabs button[data-view="jobs"]')
    page.click(f'#jobs tr[data-job="{live["id"]}"]')
    _wait(lambda: page.locator("#job-actions button").all_inner_texts() == ["Pause", "Cancel"], 20,
          "the queued job's buttons")
    page.fill("#job-priority", "80")
    page.click("#job-priority-set")
    page.fill("#job-pool", "night")
    page.click("#job-pool-set")
    _wait(lambda: (lambda j: j["priority"] == 80 and j["pool"] == "night")(farm.job(live["id"])), 20, "the edits")
    page.locator("#job-actions button", has_text="Pause").click()
    _wait(lambda: page.locator("#job-actions button").all_inner_texts() == ["Resume", "Cancel"], 20,
          "the paused job's buttons")
    page.screenshot(path=str(shots / "05-paused-job.png"), full_page=True)
    page.locator("#job-actions button", has_text="Cancel").click()
    _wait(lambda: farm.job(live["id"])["state"] == "cancelled", 20, "the cancel")

    # Dependencies: a job waiting for another (the farm is still drained), shown on both
    # jobs' pages; a cycle refused with its message; the wrangler removes the dependency.
    upstream = farm.upload({"name": "upstream", "frames": "1", "overrides": SMALL}, EXAMPLE, token=alice).json()
    downstream = farm.upload({"name": "downstream", "frames": "1", "overrides": SMALL,
                              "depends_on": [upstream["id"]]}, EXAMPLE, token=alice).json()
    assert downstream["state"] == "waiting"
    page.click(f'#jobs tr[data-job="{downstream["id"]}"]')
    _wait(lambda: page.locator("#job-deps tr").all_inner_texts() == ["waits for\tupstream\tqueued\tRemove"], 20,
          "the dependency's row")
    assert page.locator("#job-actions button").all_inner_texts() == ["Pause", "Cancel"]
    assert page.inner_text("#job-state") == "waiting"
    cells = _table_cells(page, f'#jobs tr[data-job="{downstream["id"]}"]')
    assert cells[0][1] == "waiting", cells
    page.screenshot(path=str(shots / "06-waiting-job.png"), full_page=True)
    page.locator(f'#job-deps tr[data-dependency="{upstream["id"]}"] a').click()  # to the job it waits for
    _wait(lambda: page.inner_text("#job-name") == "upstream", 20, "the upstream job's page")
    _wait(lambda: page.locator("#job-deps tr").all_inner_texts() == ["waited for by\tdownstream\twaiting\t"], 20,
          "the dependent's row")
    page.fill("#job-dep-id", downstream["id"])
    page.click("#job-dep-add-set")
    _wait(lambda: "cycle" in page.inner_text("#status"), 20, "the cycle's refusal")
    assert f'{upstream["id"]} -> {downstream["id"]} -> {upstream["id"]}' in page.inner_text("#status")
    page.click(f'#jobs tr[data-job="{downstream["id"]}"]')
    page.locator(f'#job-deps tr[data-dependency="{upstream["id"]}"] button', has_text="Remove").click()
    _wait(lambda: farm.job(downstream["id"])["state"] == "queued", 20, "the removal")
    _wait(lambda: page.locator("#job-deps tr").all_inner_texts() == ["none"], 20, "no dependency left")
    with farm.api() as api:
        for job in (upstream, downstream):
            api.post(f"/api/v1/jobs/{job['id']}/cancel").raise_for_status()

    # Enable the worker again; the last rendered frames over the farm.
    page.click('#tabs button[data-view="workers"]')
    row.locator("button", has_text="Enable").click()
    _wait(lambda: "yes" in row.inner_text(), 20, "the enable")
    page.click('#tabs button[data-view="recent"]')
    page.wait_for_selector("#recent img")
    _wait(lambda: page.evaluate("[...document.querySelectorAll('#recent img')].every(i => i.complete "
                                "&& i.naturalWidth > 0)"), 60, "the last rendered frames")
    assert "cornell-beauty" in page.inner_text("#recent")
    page.screenshot(path=str(shots / "07-last-rendered.png"), full_page=True)

    # Signing out ends the session: the API answers the browser 401 again.
    page.click("#logout")
    page.wait_for_selector("#login:not([hidden])")
    assert page.evaluate("fetch('/api/v1/jobs').then(r => r.status)") == 401
    context.close()


def test_a_submitter_sees_no_buttons_for_another_owners_job(browser, farm: FarmServer) -> None:  # type: ignore[no-untyped-def]
    alice = _token(farm, "alice", "submitter")
    bob = _token(farm, "bob", "submitter")
    job = farm.upload({"name": "alices-shot", "frames": "1-250", "overrides": SMALL}, EXAMPLE, token=alice).json()
    context = browser.new_context()
    page = context.new_page()
    page.goto(farm.url + "/")
    page.fill("#token", bob)
    page.click("#login button[type=submit]")
    page.click(f'#jobs tr[data-job="{job["id"]}"]')
    page.wait_for_selector("#job:not([hidden])")
    assert page.locator("#job-actions button").count() == 0
    assert "only its owner or a wrangler" in page.inner_text("#job-actions")
    # The task list comes a page at a time.
    _wait(lambda: page.inner_text("#taskpage") == "1-100 of 250", 20, "the first page of tasks")
    assert page.locator("#tasks tr").count() == 100
    page.click("#tasks-next")
    _wait(lambda: page.inner_text("#taskpage") == "101-200 of 250", 20, "the second page")
    assert page.locator("#tasks tr").first.locator("td").first.inner_text() == "100"
    page.click("#tasks-next")
    _wait(lambda: page.inner_text("#taskpage") == "201-250 of 250", 20, "the last page")
    assert page.locator("#tasks-next").is_disabled()
    # A worker token does not open a session.
    worker = httpx.post(farm.url + "/api/v1/session", json={"token": farm.worker_token})
    assert worker.status_code == 403
    context.close()
