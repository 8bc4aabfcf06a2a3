"""Drives seamap's viewer page in headless Chromium (Debian's, through Playwright) and
reports what it drew.

Usage: viewer_check.py URL SESSION SCREENSHOT.png
Opens URL/?session=SESSION and waits for the map; prints `loaded VOXELS MS` (the voxel
instances drawn, and milliseconds from navigation to the first drawn map), then reads
lines from stdin while noting the wall-clock time each new map version is first drawn,
until `done VERSION` comes and that version is drawn. Then it clicks a drawn voxel, waits
for the point query's answer, measures the frame rate, saves the screenshot, and prints
one JSON line: {"listed" (rows for the session in the list), "vehicles" and "path_points"
(drawn), "voxels", "with_free" ({"voxels", "drawn_as", "fps"} once free voxels are shown too), "map_version", "drawn_at": {version: unix seconds}, "click":
{"centre", "probability"}, "fps", "session_table" (the session list's widths at the
1280 x 800 viewport: see session_table()), "console_errors"}. The browser:
SEAMAP_CHROMIUM, else /usr/bin/chromium.
"""
import json
import os
import queue
import sys
import threading
import time

from playwright.sync_api import sync_playwright


def session_table(page, session):
    """The session list's widths against its panel's: the table's and the panel's
    scrollWidth and clientWidth, how far the table's right edge and the row of `session`'s
    state cell reach past the panel's inner right edge (px, <= 0 when inside), and the
    state cell's scrollWidth and clientWidth (its text shown whole when the first is at
    most the second)."""
    return page.evaluate("""(session) => {
        const table = document.getElementById('session-table');
        const side = document.getElementById('side');
        const inner = side.getBoundingClientRect().left + side.clientLeft + side.clientWidth;
        const state = document.querySelector(`tr.session[data-session='${session}'] td:last-child`);
        return {
            rows: table.tBodies[0].rows.length,
            table_scroll_width: table.scrollWidth, table_client_width: table.clientWidth,
            panel_scroll_width: side.scrollWidth, panel_client_width: side.clientWidth,
            table_past_panel: table.getBoundingClientRect().right - inner,
            state_past_panel: state.getBoundingClientRect().right - inner,
            state_scroll_width: state.scrollWidth, state_client_width: state.clientWidth,
        };
    }""", session)


def main():
    url, session, screenshot = sys.argv[1:4]
    browser_path = os.environ.get("SEAMAP_CHROMIUM", "/usr/bin/chromium")
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(l.strip()) for l in sys.stdin], daemon=True).start()
    errors = []
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=browser_path,
            headless=True,
            args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
        )
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        started = time.time()
        page.goto(f"{url}/?session={session}")
        page.wait_for_function("Number(document.getElementById('view').dataset.voxels || 0) > 0", timeout=60000)
        loaded_ms = (time.time() - started) * 1000
        view = page.locator("#view")
        print(f"loaded {view.get_attribute('data-voxels')} {loaded_ms:.0f}", flush=True)

        drawn_at, until, deadline = {}, None, time.time() + 120
        while time.time() < deadline:
            version = int(view.get_attribute("data-map-version") or 0)
            drawn_at.setdefault(version, time.time())
            try:
                line = lines.get_nowait()
                if line.startswith("done "):
                    until = int(line.split()[1])
            except queue.Empty:
                pass
            if until is not None and version >= until:
                break
            time.sleep(0.02)
        else:
            sys.exit(f"version {until} was not drawn; last drawn {max(drawn_at)}")

        # Click the drawn voxel nearest the screen's centre.
        target = page.evaluate("""() => {
            const v = window.seamapViewer.drawnVoxels();
            const r = document.querySelector('#view canvas').getBoundingClientRect();
            let best = null, bestD = Infinity;
            for (const voxel of v) {
                const s = window.seamapViewer.screenPosition(voxel.x, voxel.y, voxel.z);
                const d = (s.x - r.left - r.width / 2) ** 2 + (s.y - r.top - r.height / 2) ** 2;
                if (d < bestD) { bestD = d; best = s; }
            }
            return best;
        }""")
        page.mouse.click(target["x"], target["y"])
        page.wait_for_function("document.getElementById('info').dataset.probability !== undefined", timeout=10000)
        info = page.locator("#info")
        click = {
            "centre": json.loads(info.get_attribute("data-centre")),
            "probability": float(info.get_attribute("data-probability")),
        }
        time.sleep(3)  # the status line's frame rate is over the last second
        fps = float(view.get_attribute("data-fps"))
        page.screenshot(path=screenshot)
        # Free voxels too: more than the page draws as cubes.
        occupied_only = view.get_attribute("data-voxels")
        page.check("#show-free")
        page.wait_for_function(f"document.getElementById('view').dataset.voxels !== '{occupied_only}'", timeout=10000)
        time.sleep(3)
        with_free = {"voxels": int(view.get_attribute("data-voxels")), "drawn_as": view.get_attribute("data-drawn-as"),
                     "fps": float(view.get_attribute("data-fps"))}
        result = {
            "listed": page.locator(f"tr.session[data-session='{session}']").count(),
            "session_table": session_table(page, session),
            "vehicles": int(view.get_attribute("data-vehicles") or 0),
            "path_points": int(view.get_attribute("data-path-points") or 0),
            "voxels": int(occupied_only),
            "map_version": int(view.get_attribute("data-map-version")),
            "loaded_ms": loaded_ms,
            "drawn_at": {str(k): v for k, v in drawn_at.items()},
            "click": click,
            "fps": fps,
            "with_free": with_free,
            "console_errors": errors,
        }
        browser.close()
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
