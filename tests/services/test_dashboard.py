"""The dashboard in a real browser (Playwright driving Debian's Chromium) against real processes:
`prism api`, `prism trainer` and a `prism worker` on PostgreSQL and Redis.

A screenshot of each page goes to test-artifacts/dashboard/ (kept out of git)."""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import playwright.sync_api as playwright_sync
import pytest
from svc_helpers import READ, WRITE, auth
from svc_procs import ROOT, Proc, free_port, service_env, wait_until

pytestmark = [pytest.mark.services, pytest.mark.browser, pytest.mark.slow]
expect = playwright_sync.expect

CHROMIUM = os.environ.get("PRISM_CHROMIUM", "/usr/bin/chromium")
SHOTS = ROOT / "test-artifacts" / "dashboard"
# a block_brake campaign with unsafe labels, two iterations, done in well under a minute
CONFIG = {"n0": 2, "n_i": 1, "iterations": 1, "n_val": 1, "n_test": 1, "monitor": {"max_epochs": 20}}
WAIT_MS = 180_000  # the longest a page may take to show what the processes did (not a timing claim)


class Stack:
    def __init__(self, env: dict[str, str], tmp: Path) -> None:
        self.env, self.tmp = env, tmp
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.procs = [Proc(["api", "--host", "127.0.0.1", "--port", str(self.port)], env, tmp / "api.log")]
        self.http = httpx.Client(base_url=self.base, timeout=10)
        wait_until(self._ready, "the API to answer /readyz")

    def _ready(self) -> bool:
        try:
            return self.http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False

    def start_labeling(self) -> None:
        self.procs += [
            Proc(["trainer"], self.env, self.tmp / "trainer.log"),
            Proc(["worker"], self.env, self.tmp / "worker.log"),
        ]

    def campaign(self) -> int:
        body = {"scenario": "block_brake", "seeds": list(range(8)), "config": CONFIG}
        r = self.http.post("/v1/campaigns", headers=auth(WRITE), json=body)
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    def status(self, cid: int) -> str:
        return str(self.http.get(f"/v1/campaigns/{cid}", headers=auth(READ)).json()["status"])

    def close(self) -> None:
        self.http.close()
        for p in self.procs:
            p.stop()


@pytest.fixture
def stack(pg_empty, redis_url, tmp_path) -> Iterator[Stack]:
    # the worker renders replays offscreen (the test session itself runs with MUJOCO_GL=disable)
    s = Stack(service_env(pg_empty, redis_url, tmp_path, MUJOCO_GL="egl"), tmp_path)
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: run scripts/ensure-chromium (make test does)")
    with playwright_sync.sync_playwright() as pw:
        # Debian's Chromium, never a downloaded build; no sandbox, since the tests run as root
        args = ["--no-sandbox", "--autoplay-policy=no-user-gesture-required"]
        b = pw.chromium.launch(executable_path=CHROMIUM, args=args)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser, stack):
    context = browser.new_context(base_url=stack.base, viewport={"width": 1280, "height": 900})
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    yield pg
    context.close()
    assert not errors, errors  # no uncaught exception in the page's scripts


def shot(page, name: str, full_page: bool = True) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=full_page)


def in_view(page, selector: str) -> bool:
    return bool(
        page.evaluate(
            "(s) => { const r = document.querySelector(s).getBoundingClientRect();"
            " return r.height > 0 && r.top >= 0 && r.bottom <= window.innerHeight; }",
            selector,
        )
    )


def log_in(page, key: str) -> None:
    page.goto("/ui/")
    expect(page.locator("#login")).to_be_visible()
    page.fill("#key", key)
    page.click("#login-button")


def test_a_campaign_page_follows_its_campaign_and_plays_a_label_replay(stack, page):
    cid = stack.campaign()
    page.goto("/ui/")
    expect(page.locator("#login")).to_be_visible()
    shot(page, "0-key")
    log_in(page, WRITE)
    row = page.locator(f"#campaigns tr[data-id='{cid}']")
    expect(row.locator(".status")).to_have_text("active")
    shot(page, "1-campaigns")
    row.click()
    expect(page.locator("#status")).to_have_text("active")
    expect(page.locator("#cancel")).to_be_enabled()  # a write key may cancel

    stack.start_labeling()  # from here on the page only polls: it is never reloaded
    expect(page.locator("#status")).to_have_text("done", timeout=WAIT_MS)
    expect(page.locator("#table1 tbody tr")).to_have_count(2)  # iterations 0 and 1, as they arrived
    expect(page.locator("#refine-curve svg")).to_have_count(1)
    # the latest monitor's training curve: train and held-out loss per epoch, the kept epoch marked
    expect(page.locator("#training-curve svg polyline").first).to_be_visible()
    expect(page.locator("#training-curve .legend")).to_contain_text("training loss")
    expect(page.locator("#training-summary")).to_contain_text("monitor of iteration 1:")
    expect(page.locator("#by-phase-table")).to_be_visible()
    expect(page.locator("#fig3 svg polyline")).to_have_count(1)
    expect(page.locator("#fig4-canvas")).to_be_visible()
    expect(page.locator("#cancel")).to_be_disabled()  # nothing to cancel once done

    # a finished campaign's rate is its mean, not the "0.0" of two polls that saw no new label
    expect(page.locator("#rate")).to_contain_text("(mean)")
    assert page.locator("#rate").inner_text() != "0.0" and page.locator("#eta").inner_text() == "–"
    # the page uses the width it has: Fig. 3 and the curve are not 560-pixel islands
    width = page.evaluate("window.innerWidth")
    assert page.evaluate("document.querySelector('#fig3 svg').getBoundingClientRect().width") > 0.75 * width
    # Table I says what n_labels counts, and warns of the zero-width intervals of one test trajectory
    expect(page.locator("#labels-note")).to_contain_text("n_labels: the labels trained on")
    expect(page.locator("#ci-warning")).to_contain_text("with 1 test trajectory")
    assert page.locator("#table1 td.degenerate").count() > 0
    # Fig. 3's phases have a legend, in colours that are neither the safe blue nor the unsafe red
    legend = page.locator("#fig3 .phase-legend").first
    expect(legend).to_contain_text("accelerate")
    expect(legend).to_contain_text("unsafe label")
    fills = page.evaluate(
        "[...document.querySelectorAll('#fig3 rect.phase-band')].map(r => r.getAttribute('fill'))"
    )
    assert fills and not {"#2d6fbe", "#c8372d"} & set(fills)

    # a label far down the page: its replay plays in view, beside the list, not at the top
    unsafe = page.locator("tr.label-row", has=page.locator("td.unsafe")).last
    unsafe.scroll_into_view_if_needed()
    page.mouse.wheel(0, 5000)
    unsafe.click()
    video = page.locator("video#replay")
    expect(video).to_be_attached(timeout=WAIT_MS)  # rendered by the worker meanwhile
    page.wait_for_function(
        "() => { const v = document.querySelector('video#replay');"
        " return v && v.readyState >= 1 && v.duration > 0; }",
        timeout=WAIT_MS,
    )
    page.wait_for_function("() => document.querySelector('video#replay').currentTime > 0", timeout=WAIT_MS)
    duration = page.evaluate("document.querySelector('video#replay').duration")
    assert duration > 0
    expect(page.locator("#replay-status")).to_have_text("rendered")
    assert page.evaluate("window.scrollY") > 0 and in_view(page, "video#replay")
    shot(page, "2b-replay-in-view", full_page=False)
    expect(page.locator("#failures")).to_contain_text("no failed chunks")
    shot(page, "2-campaign")
    # the list page shows the live worker the stack started (GET /v1/workers)
    page.goto("/ui/#/")
    expect(page.locator("#workers tbody tr")).to_have_count(1)
    expect(page.locator("#workers tbody tr td").nth(1)).to_have_text(re.compile("idle|busy"))


def test_the_phase_table_follows_the_task_order_not_the_alphabet(stack, page):
    log_in(page, READ)
    expect(page.locator("#campaigns")).to_be_visible()
    task = ["Approach", "Pick", "Transfer", "Place", "Leave"]  # g1_conveyor's phases, in time order
    figures = {"curves": [{"phases": [{"phase": p} for p in task]}]}
    counts = [{"phase": p, "reason": "mrc_reached", "count": 3} for p in sorted(task)]  # as SQL groups them
    rows = page.evaluate(
        """([f, counts]) => { const box = document.createElement("div");
           prism.drawByPhase(box, counts, prism.phaseOrder(f));
           return [...box.querySelectorAll("tbody tr td:first-child")].map(td => td.textContent); }""",
        [figures, counts],
    )
    assert rows == task


TRACE = "Traceback (most recent call last):\nRuntimeError: boom"


def test_a_failed_chunk_shows_its_traceback_folded_and_one_without_its_error_line(stack, page):
    log_in(page, WRITE)
    expect(page.locator("#campaigns")).to_be_visible()
    failures = [
        {"chunk_id": 7, "iteration": 1, "kind": "label", "status": "queued", "attempts": 2, "worker": "h:12",
         "error": "RuntimeError: boom", "traceback": TRACE},
        {"chunk_id": 8, "iteration": 1, "kind": "label", "status": "failed", "attempts": 1, "worker": None,
         "error": "bad state", "traceback": None},
    ]  # fmt: skip
    cells = page.evaluate(
        """(list) => { const t = document.createElement("table"); prism.drawFailures(t, list);
           return [...t.querySelectorAll("tbody tr")].map(r => [r.cells[0].textContent,
             r.querySelector("details summary")?.textContent ?? null,
             r.querySelector("pre")?.textContent ?? null]); }""",
        failures,
    )
    assert cells == [
        ["7", "RuntimeError: boom", TRACE],
        ["8", None, None],
    ]


def test_a_read_key_cannot_cancel_a_campaign_from_the_page(stack, page):
    cid = stack.campaign()  # no trainer runs: it stays active
    log_in(page, READ)
    page.goto(f"/ui/#/campaigns/{cid}")
    expect(page.locator("#status")).to_have_text("active")
    expect(page.locator("#cancel")).to_be_disabled()
    page.evaluate(f"prism.cancel({cid})")  # what the button would do, asked for anyway
    expect(page.locator("#message")).to_contain_text("lacks the 'write' scope")
    assert stack.status(cid) == "active"
    shot(page, "3-read-key")


def test_no_page_works_without_a_key(stack, page):
    cid = stack.campaign()
    for url in ("/ui/", f"/ui/#/campaigns/{cid}"):
        page.goto(url)
        expect(page.locator("#login")).to_be_visible()
        expect(page.locator("#campaigns")).to_have_count(0)
        expect(page.locator("#status")).to_have_count(0)
    # a key the server does not know is refused, and nothing is shown either
    log_in(page, "not-a-key")
    expect(page.locator("#login-error")).to_have_text("unknown API key")
    page.goto(f"/ui/#/campaigns/{cid}")
    expect(page.locator("#login")).to_be_visible()
    expect(page.locator("#status")).to_have_count(0)
