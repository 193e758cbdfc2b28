"""The console's bench in Chromium: what a therapist's page gets, measured in the browser.

    python crates/pamexo-console/benches/browser.py [--sessions 50] [--hogs 2] [--watchers 2]

(`scripts/bench-console.sh` runs it with the project's virtual environment.) It starts
`pamexo serve` at the default heartbeat bound (500 ms), makes a patient and a protocol, opens
the operator's page and `--watchers` watching tabs, starts `--hogs` busy processes, and runs
`--sessions` sessions from the operator's page. Every fifth session is stopped by the
emergency stop (Esc) one second in; one of those during a watcher's flood of 5,000 claims; the
others run to their end. It reports:
- operator_lost trips (the target is none);
- the gaps between the heartbeats the page's link thread sent (p50, p99, max);
- the emergency stop: key press to the server's stop (the `stopping` answer's server time),
  key press to the trip in the session's events (its start by the wall clock plus the trip's
  plant time; the loop is paced by the clock), key press to the trip shown on the page;
- the stop during the flood.
Times by the wall clock of one machine (the page's and the server's clocks are the same clock).
"""

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

from playwright.sync_api import expect, sync_playwright

ROOT = pathlib.Path(__file__).resolve().parents[3]
BIN = os.environ.get("PAMEXO_BIN", str(ROOT / "target" / "release" / "pamexo"))


def call(url, method, path, body=None):
    req = urllib.request.Request(url.rstrip("/") + path, method=method,
                                 data=None if body is None else json.dumps(body).encode(),
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=120) as r:
        return json.loads(r.read() or b"null")


def quantiles(xs):
    xs = sorted(xs)
    if not xs:
        return "no samples"
    q = lambda p: xs[min(len(xs) - 1, int(p * len(xs)))]
    return f"n {len(xs)}, p50 {q(0.5):.1f}, p95 {q(0.95):.1f}, p99 {q(0.99):.1f}, max {xs[-1]:.1f} ms"


def setup(url):
    p = call(url, "POST", "/api/patients", {"name": "bench", "torque_limit_n_m": "4", "max_pressure_bar_abs": "6",
        "max_speed_deg_per_s": "60", "safe_state": "exhaust", "fe.wrist_stiffness_n_m_per_rad": "3",
        "fe.wrist_damping_n_m_s_per_rad": "0.06", "ru.wrist_stiffness_n_m_per_rad": "3",
        "ru.wrist_damping_n_m_s_per_rad": "0.06", "range_deg.flexion": "60", "range_deg.extension": "52",
        "range_deg.radial": "15", "range_deg.ulnar": "22"})
    plan = call(url, "POST", f"/api/patients/{p['id']}/plans", {"direction": "flexion", "angle_deg": "5", "tolerance_deg": "1"})
    assert plan["feasible"], plan
    return call(url, "POST", f"/api/plans/{plan['id']}/protocols", {"repetitions": "2"})["id"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=50)
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--watchers", type=int, default=2)
    a = ap.parse_args()
    tmp = pathlib.Path(tempfile.mkdtemp())
    server = subprocess.Popen([BIN, "serve", "--listen", "127.0.0.1:0", "--data", str(tmp / "data")],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    url = server.stdout.readline().strip()
    hogs = []
    try:
        proto = setup(url)
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(a.hogs)]
        chromium = os.environ.get("PAMEXO_CHROMIUM") or shutil.which("chromium")
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
            op = b.new_context(viewport={"width": 1280, "height": 800}).new_page()
            op.goto(url + "#session")
            expect(op.locator("body")).to_have_attribute("data-ready", "1")
            watchers = []
            for _ in range(a.watchers):
                w = b.new_context(viewport={"width": 1024, "height": 768}).new_page()
                w.goto(url + "#session")
                watchers.append(w)
            expect(op.locator("#role")).to_contain_text("operator", timeout=10_000)
            gaps, lost, delivered, in_events, shown, flood = [], 0, [], [], [], []
            ids = []
            for i in range(a.sessions):
                expect(op.locator("#protocol-select option[value='%d']" % proto)).to_have_count(1)
                op.select_option("#protocol-select", str(proto))
                op.click("#start")
                op.keyboard.press("Enter")
                expect(op.locator("#st-session")).to_contain_text("running", timeout=60_000)
                sid = int(op.locator("#st-session").inner_text().split()[0].lstrip("#"))
                ids.append(sid)
                stop = i % 5 == 4
                if stop:
                    time.sleep(1.0)
                    if i == 4 and watchers:
                        watchers[0].evaluate("() => { for (let k = 0; k < 5000; k++) sendWs({ type: 'claim' }); }")
                    op.keyboard.press("Escape")
                expect(op.locator("body")).to_have_attribute("data-ended", str(sid), timeout=120_000)
                op.evaluate("() => state.link.postMessage({ op: 'stats' })")
                op.wait_for_function("() => state.beatGaps !== undefined")
                gaps += op.evaluate("() => state.beatGaps")
                op.evaluate("() => { state.beatGaps = undefined; }")
                trip = op.get_attribute("body", "data-trip") or ""
                s = call(url, "GET", f"/api/sessions/{sid}")
                kind = (s.get("summary") or {}).get("trip") or {}
                if kind.get("kind") == "operator_lost":
                    lost += 1
                if stop:
                    d = float(op.get_attribute("body", "data-stop-delivered-ms"))
                    (flood if i == 4 and watchers else delivered).append(d)
                    shown.append(float(op.get_attribute("body", "data-stop-shown-ms")))
                    clicked = json.loads(op.evaluate("() => JSON.stringify(state.stopAt)"))["wall"]
                    ev = s["summary"]["started_utc_s"] * 1000 + kind["time_s"] * 1000
                    in_events.append(ev - clicked)
                if op.locator("#alarm").is_visible():
                    op.click("#alarm-ack")
                    expect(op.locator("#alarm")).to_be_hidden(timeout=10_000)
                print(f"session {sid}: {kind.get('kind', 'completed')} ({trip})", flush=True)
            b.close()
        print(f"\n{a.sessions} sessions at the default heartbeat bound (500 ms), {a.watchers} watching tabs, "
              f"{a.hogs} busy processes on {os.cpu_count()} CPUs")
        print(f"operator_lost trips: {lost}")
        print(f"heartbeat gaps (the link thread's sends): {quantiles(gaps)}")
        print(f"emergency stop, key to the server's stop: {quantiles(delivered)}")
        print(f"emergency stop, key to the trip in the events: {quantiles(in_events)}")
        print(f"emergency stop, key to the trip shown on the page: {quantiles(shown)}")
        print(f"emergency stop during a watcher's flood, key to the server's stop: {quantiles(flood)}")
    finally:
        for h in hogs:
            h.kill()
        server.terminate()
        server.wait(timeout=30)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
