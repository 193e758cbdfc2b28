"""The therapist's console end to end in headless Chromium (Debian's package, driven by
Playwright for Python): a patient with a bad value shows the field's error; a plan, a protocol
and a session whose live plots receive frames; Space on another page (the header keeps the
session's state and the emergency stop on every page) trips the session and the page shows the
trip and the safe valve states; a server killed mid-session is shown as "state unknown", and after
its restart the lost session is no longer shown as running; a second session whose operator's tab is closed
trips (operator_lost); the review opens both. No page logs a console error. Screenshots at
1280 x 800 and 1024 x 768 are kept in PAMEXO_ARTIFACTS (default: target/console-screenshots).

PAMEXO_BIN names the program (default: target/release/pamexo); PAMEXO_CHROMIUM the browser
(default: chromium on the PATH)."""

import os
import re
import pathlib
import shutil
import socket
import ssl
import subprocess
import time

import pytest
from playwright.sync_api import expect, sync_playwright

ROOT = pathlib.Path(__file__).resolve().parents[4]
BIN = os.environ.get("PAMEXO_BIN", str(ROOT / "target" / "release" / "pamexo"))
ART = pathlib.Path(os.environ.get("PAMEXO_ARTIFACTS", ROOT / "target" / "console-screenshots"))


def chromium():
    path = os.environ.get("PAMEXO_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        if os.environ.get("PAMEXO_SKIP_BROWSER") == "1":
            pytest.skip("no Chromium and PAMEXO_SKIP_BROWSER=1")
        pytest.fail("no Chromium: apt-get install chromium, or set PAMEXO_CHROMIUM")
    return path


@pytest.fixture()
def server(tmp_path):
    proc = subprocess.Popen(
        # a heartbeat bound of 2 s, not the default 0.5 s: on a loaded CI machine Chromium's
        # timers stall for more than 0.5 s, and the session then trips operator_lost, as it
        # should (the bound itself is tested in tests/serve.rs and measured in the bench)
        [BIN, "serve", "--listen", "127.0.0.1:0", "--data", str(tmp_path / "data"), "--heartbeat-ms", "2000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = proc.stdout.readline().strip()
    assert url.startswith("http://"), url
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture()
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium(), args=["--no-sandbox", "--disable-gpu"])
        yield b
        b.close()


class Console:
    """A page with its console errors collected."""

    def __init__(self, browser, url, size=(1280, 800)):
        self.ctx = browser.new_context(viewport={"width": size[0], "height": size[1]})
        self.page = self.ctx.new_page()
        self.errors = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.url = url

    def open(self, hash_=""):
        self.page.goto(self.url + hash_)
        expect(self.page.locator("body")).to_have_attribute("data-ready", "1")
        return self.page

    def shot(self, name):
        ART.mkdir(parents=True, exist_ok=True)
        self.page.screenshot(path=str(ART / f"{name}.png"))


PROFILE_OK = {"name": "anna", "torque_limit_n_m": "3.5", "range_deg.flexion": "50"}


def make_patient_and_protocol(c):
    page = c.open("#patients")
    page.fill("#operator-name", "Ana")
    for k, v in {**PROFILE_OK, "torque_limit_n_m": "9"}.items():
        page.fill(f"#patient-form [name='{k}']", v)
    page.click("#patient-save")
    err = page.locator("#patient-form .field-error")
    expect(err).to_contain_text("9")
    expect(err).to_contain_text("4]")
    expect(page.locator("#patient-form [name='torque_limit_n_m']")).to_have_attribute("aria-invalid", "true")
    expect(page.locator("#patient-error")).to_contain_text("patient.torque_limit_n_m = 9")
    c.shot("patients-field-error-1280x800")
    page.fill("#patient-form [name='torque_limit_n_m']", PROFILE_OK["torque_limit_n_m"])
    page.click("#patient-save")
    expect(page.locator("#patient-error")).to_have_text("saved")
    # a success in the success style; the stored values read back as typed (50, not
    # 49.99999999999999 after degrees to radians and back)
    expect(page.locator("#patient-error")).to_have_class("ok")
    expect(page.locator("#patient-form [name='range_deg.flexion']")).to_have_value("50")
    expect(page.locator("#patient-form [name='range_deg.extension']")).to_have_value("52")
    expect(page.locator("#patients-table tbody tr")).to_have_count(1)

    page.click("nav a[data-page=plan]")
    # an infeasible request: its binding cause and the angle the closest plan reaches
    page.fill("#plan-form [name='angle_deg']", "48")
    page.click("#plan-go")
    expect(page.locator("#plan-infeasible")).to_contain_text("Infeasible", timeout=60_000)
    expect(page.locator("#plan-infeasible")).to_contain_text("Reachable")
    expect(page.locator("#protocol-form")).to_be_hidden()
    c.shot("plan-infeasible-1280x800")
    page.fill("#plan-form [name='angle_deg']", "5")
    page.click("#plan-go")
    expect(page.locator("#protocol-form")).to_be_visible(timeout=60_000)
    expect(page.locator("#plan-result table.plans tbody tr").first).to_be_visible()
    # the table's signed angles are explained: 5 deg of flexion peaks near -5
    expect(page.locator("#plan-signs")).to_contain_text("flexion and radial deviation negative")
    expect(page.locator("#plan-signs")).to_contain_text("near −5 deg")
    # any plan of the list may become the protocol; the first is the default
    expect(page.locator("#protocol-plan")).to_have_value("1")
    assert page.locator("#protocol-plan option").count() == page.locator("#plan-result table.plans tbody tr").count()
    page.click("#protocol-go")
    expect(page.locator("#protocol-done")).to_contain_text("made", timeout=60_000)
    frame = page.frame_locator("#plan-frame")
    expect(frame.locator("body")).to_have_attribute("data-ready", "1", timeout=30_000)
    c.shot("plan-1280x800")


def start(page):
    page.click("nav a[data-page=session]")
    expect(page.locator("#role")).to_contain_text("operator")
    expect(page.locator("#protocol-select option")).not_to_have_count(0)
    page.click("#start")
    # Start asks first, naming the patient and the protocol; Enter confirms
    expect(page.locator("#start-confirm")).to_be_visible()
    expect(page.locator("#start-question")).to_contain_text("anna")
    expect(page.locator("#start-question")).to_contain_text("#")
    page.keyboard.press("Enter")
    expect(page.locator("#start-confirm")).to_be_hidden()
    # the live plots receive frames: the plant time moves and the frame rate is shown
    expect(page.locator("#st-time")).to_contain_text("exercise 1", timeout=60_000)
    t1 = page.locator("#st-time").inner_text()
    time.sleep(0.5)
    assert page.locator("#st-time").inner_text() != t1, "the live view does not move"
    # frames arrive (their rate is a target of the console's benchmark, not of this test)
    fps = 0.0
    for _ in range(50):
        fps = float(page.get_attribute("body", "data-fps") or 0)
        if fps > 0:
            break
        time.sleep(0.1)
    assert fps > 0, "no frames counted"
    print(f"frames counted by the page: {fps:.0f} per second")
    assert page.locator("#charts .chart canvas").count() == 4
    # the angle chart spans the movement (5 deg), not the permitted range (-50 to 52 deg)
    lo, hi = page.evaluate("() => [live.charts[0].scales.y.min, live.charts[0].scales.y.max]")
    assert hi - lo < 30, (lo, hi)
    assert page.locator("#wrist-views svg").count() >= 2


def test_the_console_end_to_end(server, browser):
    c = Console(browser, server)
    make_patient_and_protocol(c)
    page = c.page
    nav = page.evaluate("() => performance.getEntriesByType('navigation')[0].duration")
    print(f"the page loaded in {nav:.0f} ms (navigation timing)")

    # session 1: the emergency stop from another page: the header keeps the session's state and
    # the stop, and Space stops with the focus on the link just clicked
    start(page)
    time.sleep(1.0)
    c.shot("session-live-1280x800")
    page.click("nav a[data-page=review]")
    expect(page.locator("#estop-all")).to_be_visible()
    expect(page.locator("#hdr-state")).to_contain_text("running")
    page.keyboard.press(" ")
    expect(page.locator("body")).to_have_attribute("data-trip", "operator_stop", timeout=5_000)
    expect(page.locator("#hdr-state")).to_contain_text("TRIPPED")
    # the trip is a latched high-priority alarm: a banner and a sound in 150-1000 Hz
    expect(page.locator("#alarm")).to_be_visible()
    expect(page.locator("#alarm-text")).to_contain_text("operator_stop")
    expect(page.locator("body")).to_have_attribute("data-alarm", "latched")
    expect(page.locator("body")).to_have_attribute("data-alarm-sound", re.compile(r"^880 Hz"))
    c.shot("review-tripped-header-1280x800")
    page.click("nav a[data-page=session]")
    expect(page.locator("#st-supervisor")).to_contain_text("TRIPPED")
    expect(page.locator("#st-valves")).to_contain_text("supply shut off")
    assert "charge" not in page.locator("#st-valves").inner_text()
    expect(page.locator("#events li.trip")).to_contain_text("operator_stop")
    expect(page.locator("body")).to_have_attribute("data-ended", "1", timeout=15_000)
    # the alarm stays latched after the session ended, until acknowledged
    expect(page.locator("#alarm")).to_be_visible()
    c.shot("session-tripped-1280x800")
    page.click("#alarm-ack")
    expect(page.locator("#alarm")).to_be_hidden(timeout=5_000)
    expect(page.locator("body")).to_have_attribute("data-alarm", "acknowledged")
    expect(page.locator("#notices")).to_contain_text("acknowledged by Ana")

    # session 2: the operator's tab is closed; a watching tab sees the trip. Its protocol
    # repeats the exercise, so that it still runs when the tab closes on a slow machine
    page.click("nav a[data-page=plan]")
    page.fill("#protocol-form [name='repetitions']", "8")
    page.click("#protocol-go")
    expect(page.locator("#protocol-done")).to_contain_text("protocol 2 made", timeout=60_000)
    start(page)
    expect(page.locator("#protocol-select")).to_have_value("2")
    watcher = Console(browser, server, size=(1024, 768))
    wpage = watcher.open("#session")
    expect(wpage.locator("#role")).to_contain_text("watching")
    expect(wpage.locator("#start")).to_be_disabled()
    expect(wpage.locator("#st-time")).to_contain_text("exercise 1", timeout=10_000)
    watcher.shot("session-watching-1024x768")
    assert wpage.get_attribute("body", "data-ended") != "2", "session 2 ended before its tab closed"
    page.close()
    expect(wpage.locator("body")).to_have_attribute("data-trip", "operator_lost", timeout=5_000)
    expect(wpage.locator("body")).to_have_attribute("data-ended", "2", timeout=15_000)
    watcher.shot("session-operator-lost-1024x768")

    # the review of both
    wpage.click("nav a[data-page=review]")
    rows = wpage.locator("#sessions-table tbody tr")
    expect(rows).to_have_count(2)
    for i, kind in [(0, "operator_stop"), (1, "operator_lost")]:
        rows.nth(i).locator("button").click()
        expect(wpage.locator("#review-detail ol.events li.trip")).to_contain_text(kind)
        expect(wpage.locator("#review-detail a", has_text="trace.csv")).to_have_count(1)
        report = wpage.frame_locator("#review-frame")
        expect(report.locator("body")).to_have_attribute("data-ready", "1", timeout=30_000)
    watcher.shot("review-1024x768")
    wpage.click("nav a[data-page=progress]")
    expect(wpage.locator("#progress-table tbody tr")).to_have_count(2)
    # the operator's stop is a stop, the lost operator a trip; neither is drawn as a range
    expect(wpage.locator("#progress-total")).to_contain_text("1 with a trip, 1 stopped by the operator")
    expect(wpage.locator("#progress-table tbody tr").nth(0)).to_contain_text("stopped by the operator")
    expect(wpage.locator("#progress-table tbody tr").nth(1)).to_contain_text("trip: operator_lost")
    expect(wpage.locator("#progress-chart canvas")).to_have_count(1)
    watcher.shot("progress-1024x768")
    big = Console(browser, server)
    bpage = big.open("#review")
    big.shot("review-1280x800")
    assert c.errors == [], c.errors
    assert watcher.errors == [], watcher.errors
    assert big.errors == [], big.errors
    for name in ["patients-field-error-1280x800", "session-live-1280x800", "session-watching-1024x768", "review-1024x768"]:
        assert (ART / f"{name}.png").stat().st_size > 10_000
    del bpage


def test_a_dead_server_is_shown_as_unknown_and_its_lost_session_not_as_running(tmp_path, browser):
    data = str(tmp_path / "data")

    def serve(listen):
        proc = subprocess.Popen(
            [BIN, "serve", "--listen", listen, "--data", data, "--heartbeat-ms", "2000"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        url = proc.stdout.readline().strip()
        assert url.startswith("http://"), url
        return proc, url

    proc, url = serve("127.0.0.1:0")
    try:
        c = Console(browser, url)
        make_patient_and_protocol(c)
        page = c.page
        start(page)
        # the server dies mid-session: the page cannot know the state, and says so
        proc.kill()
        proc.wait(timeout=10)
        expect(page.locator("#hdr-state")).to_contain_text("state unknown", timeout=10_000)
        expect(page.locator("#hdr-state")).not_to_contain_text("running")
        expect(page.locator("#st-supervisor")).to_contain_text("unknown")
        expect(page.locator("#st-valves")).to_contain_text("unknown")
        # a new server on the same port and data: the page reconnects, hears that nothing runs,
        # and no longer shows the session as running or armed
        proc, _ = serve(url.removeprefix("http://").split("/")[0])
        expect(page.locator("#link")).to_contain_text("connected", timeout=20_000)
        expect(page.locator("#st-session")).to_contain_text("not running on the server any more", timeout=10_000)
        expect(page.locator("#hdr-state")).to_contain_text("not running on the server any more")
        expect(page.locator("#hdr-state")).to_have_class("badge")
        expect(page.locator("#st-supervisor")).not_to_contain_text("armed")
        expect(page.locator("#st-valves")).to_have_text("-")
        c.shot("session-server-restarted-1280x800")
    finally:
        proc.kill()
        proc.wait(timeout=10)


def serve_with(tmp_path, *extra):
    proc = subprocess.Popen(
        [BIN, "serve", "--listen", "127.0.0.1:0", "--data", str(tmp_path / "data"), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = proc.stdout.readline().strip()
    assert url.startswith(("http://", "https://")), url
    return proc, url


def test_a_frozen_page_trips_and_a_watchers_flood_does_not_hold_back_the_stop(tmp_path, browser):
    proc, url = serve_with(tmp_path, "--heartbeat-ms", "2000")
    try:
        c = Console(browser, url)
        make_patient_and_protocol(c)
        page = c.page
        page.click("nav a[data-page=plan]")
        page.fill("#protocol-form [name='repetitions']", "8")
        page.click("#protocol-go")
        expect(page.locator("#protocol-done")).to_contain_text("protocol 2 made", timeout=60_000)
        start(page)
        # a watcher floods the server with claims: its page is told what was dropped, the
        # operator's page keeps its role and its stop lands at once
        watcher = Console(browser, url, size=(1024, 768))
        wpage = watcher.open("#session")
        expect(wpage.locator("#role")).to_contain_text("watching")
        expect(page.locator("#notices")).to_contain_text("a page joined")
        wpage.evaluate("() => { for (let i = 0; i < 5000; i++) sendWs({ type: 'claim' }); }")
        expect(wpage.locator("#session-error")).to_contain_text("dropped", timeout=10_000)
        expect(page.locator("#role")).to_contain_text("operator")
        t0 = time.monotonic()
        page.keyboard.press("Escape")
        expect(page.locator("#hdr-state")).to_contain_text("TRIPPED", timeout=5_000)
        shown = time.monotonic() - t0
        print(f"the stop during a watcher's flood was shown {shown * 1e3:.0f} ms after the key")
        expect(page.locator("body")).to_have_attribute("data-trip", "operator_stop")
        expect(page.locator("body")).to_have_attribute("data-ended", "1", timeout=15_000)
        page.click("#alarm-ack")
        expect(page.locator("#alarm")).to_be_hidden(timeout=5_000)
        expect(wpage.locator("#alarm")).to_be_hidden(timeout=5_000)

        # Space right after Start stops the session: no control keeps the focus, and the stop,
        # sent while the start is still being checked, lands as soon as the session exists
        page.click("#start")
        page.keyboard.press("Enter")
        page.keyboard.press(" ")
        expect(page.locator("body")).to_have_attribute("data-trip", "operator_stop", timeout=30_000)
        expect(page.locator("#alarm")).to_be_visible()
        page.click("#alarm-ack")
        expect(page.locator("#alarm")).to_be_hidden(timeout=5_000)
        expect(page.locator("body")).to_have_attribute("data-ended", "2", timeout=20_000)

        # the operator's page freezes (its thread busy for 4 s): its link thread stops the
        # heartbeat, and the server trips the session (operator_lost) as the watcher sees
        start(page)
        expect(page.locator("#protocol-select")).to_have_value("2")
        page.evaluate("() => { setTimeout(() => { const t = Date.now(); while (Date.now() - t < 4000) {} }, 0); }")
        expect(wpage.locator("body")).to_have_attribute("data-trip", "operator_lost", timeout=10_000)
        expect(wpage.locator("#alarm")).to_be_visible()
        expect(wpage.locator("#alarm-text")).to_contain_text("operator_lost")
        watcher.shot("alarm-operator-lost-1024x768")
        # the audit log names who did what
        page.click("nav a[data-page=audit]")
        rows = page.locator("#audit-table tbody tr")
        expect(rows.filter(has_text="acknowledge")).to_have_count(2)
        expect(rows.filter(has_text="stop").first).to_contain_text("Ana")
        c.shot("audit-1280x800")
        assert c.errors == [], c.errors
        assert watcher.errors == [], watcher.errors
    finally:
        proc.kill()
        proc.wait(timeout=10)


def test_an_allowed_host_name_over_tls_serves_the_console(tmp_path):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    proc, url = serve_with(tmp_path, "--allow-host", "console.clinic.test", "--tls-cert", str(cert),
                           "--tls-key", str(key), "--tls-generate")
    assert url.startswith("https://"), url
    port = int(url.removeprefix("https://").split("/")[0].split(":")[1])
    try:
        # the certificate made for the console carries the allowed name, and the server serves it
        ctx = ssl.create_default_context(cafile=str(cert))
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            with ctx.wrap_socket(raw, server_hostname="console.clinic.test") as tls:
                tls.sendall(f"GET /api/status HTTP/1.1\r\nHost: console.clinic.test:{port}\r\nConnection: close\r\n\r\n".encode())
                head = tls.recv(4096).decode(errors="replace")
        assert head.startswith("HTTP/1.1 200"), head
        with sync_playwright() as p:
            b = p.chromium.launch(
                executable_path=chromium(),
                args=["--no-sandbox", "--disable-gpu", "--host-resolver-rules=MAP console.clinic.test 127.0.0.1"],
            )
            # the browser is not told to trust the self-signed certificate (that takes a
            # certificate store); the check above proved the certificate itself
            c = Console(b, f"https://console.clinic.test:{port}/")
            c.ctx.close()
            c.ctx = b.new_context(ignore_https_errors=True, viewport={"width": 1280, "height": 800})
            c.page = c.ctx.new_page()
            c.page.on("console", lambda m: c.errors.append(m.text) if m.type == "error" else None)
            page = c.open("#patients")
            # the live socket is wss:// to the allowed name, and the server accepts its Origin
            expect(page.locator("#link")).to_contain_text("connected", timeout=10_000)
            c.shot("console-over-tls-1280x800")
            assert c.errors == [], c.errors
            b.close()
    finally:
        proc.kill()
        proc.wait(timeout=10)


def test_an_old_protocol_after_the_limits_were_lowered_is_refused_and_planned_again(tmp_path, browser):
    proc, url = serve_with(tmp_path, "--heartbeat-ms", "2000")
    try:
        c = Console(browser, url)
        make_patient_and_protocol(c)
        page = c.page
        # the therapist lowers the permitted flexion below the protocol's 5 deg, then runs the
        # protocol made before the edit
        page.click("nav a[data-page=patients]")
        page.locator("#patients-table tbody tr").first.locator("button", has_text="edit").click()
        page.fill("#patient-form [name='range_deg.flexion']", "3")
        page.click("#patient-save")
        expect(page.locator("#patient-error")).to_have_text("saved")
        page.click("nav a[data-page=session]")
        expect(page.locator("#role")).to_contain_text("operator")
        page.click("#start")
        page.keyboard.press("Enter")
        err = page.locator("#session-error")
        expect(err).to_contain_text("limits changed since this protocol was made", timeout=60_000)
        expect(err).to_contain_text("50.00 -> 3.00")
        expect(page.locator("#st-session")).not_to_contain_text("running")
        c.shot("session-refused-limits-changed-1280x800")
        # one click plans the protocol's request again, against the limits as they are now
        page.click("#replan")
        expect(page.locator("#page-plan")).to_be_visible()
        expect(page.locator("#plan-form [name='angle_deg']")).to_have_value("5")
        # planned against the limits as they are now, the old request no longer fits: the form
        # says why at its field; a smaller angle plans
        expect(page.locator("#plan-error")).to_contain_text("permitted flexion of 3.0 degrees", timeout=60_000)
        expect(page.locator("#plan-form [name='angle_deg']")).to_have_attribute("aria-invalid", "true")
        page.fill("#plan-form [name='angle_deg']", "2")
        page.click("#plan-go")
        expect(page.locator("#protocol-form")).to_be_visible(timeout=60_000)
        c.shot("plan-again-current-limits-1280x800")
        # the old protocol is archived from the session page (a second click confirms)
        page.click("nav a[data-page=session]")
        page.click("#protocol-archive")
        expect(page.locator("#protocol-archive")).to_contain_text("Click again")
        page.click("#protocol-archive")
        expect(page.locator("#protocol-select option")).to_have_text(["(no protocol: plan one first)"])
        assert c.errors == [], c.errors
    finally:
        proc.kill()
        proc.wait(timeout=10)
