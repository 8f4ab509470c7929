#!/usr/bin/env python3
"""issue 16 item 4: the `auxft serve` page in a real browser (headless Chromium via chromedriver).

Starts `auxft serve --port 0` on a tiny model, checks that /, /app.js and /app.css are the
bytes of serve/page/ and that other paths are 404, then (unless --no-browser) loads the page,
uploads a synthetic photo through the file input, drags a box around the "mug" with the W3C
Actions API, types a name, enrols with Enter, waits for the re-run detect to list the personal
name, checks the screenshot shows personal (orange) boxes, enrols a second support photo,
refuses a bad name client-side, and renames and deletes the instance through the page.
Exit 77 (ctest SKIP_RETURN_CODE) with a message when Chromium or chromedriver is missing.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import browser_png  # noqa: E402
from browser_webdriver import ENTER, Driver  # noqa: E402

SKIP = 77
IMAGE_W, IMAGE_H = 640, 480
MUG = (360, 160, 540, 360)     # the red mug (body + handle) in the synthetic photo
DRAG = (350, 150, 550, 370)    # the box the test drags around it, image pixels
PERSONAL_RGB = (232, 89, 12)   # app.js / app.css personal colour #e8590c


def scene(x, y):
    """The synthetic photo: a red mug with a handle and a blue bottle on a soft gradient."""
    if 360 <= x < 500 and 160 <= y < 360:
        return (200, 40, 40)
    if 500 <= x < 540 and 200 <= y < 300 and not (510 <= x < 530 and 215 <= y < 285):
        return (200, 40, 40)
    if 100 <= x < 220 and 120 <= y < 400:
        return (40, 80, 200)
    return (230 - y // 8, 220 - y // 10, 200 - x // 10)


def find_browser():
    chromium = os.environ.get("AUXFT_CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    driver = os.environ.get("AUXFT_CHROMEDRIVER") or shutil.which("chromedriver")
    return chromium, driver


class Server:
    """`auxft serve` as a child process; the port comes from its first stdout line."""

    def __init__(self, exe, args, log_path):
        self.log = open(log_path, "w")
        self.process = subprocess.Popen([exe, "serve", *args], stdout=subprocess.PIPE, stderr=self.log, text=True)
        first = self._read_line(60.0)
        if " listening on http://" not in first:
            raise RuntimeError(f"auxft serve did not start: {first!r} (stderr: {log_path})")
        self.url = first.split(" listening on ")[1].split()[0]
        threading.Thread(target=lambda: [self.log.write(line) for line in self.process.stdout], daemon=True).start()

    def _read_line(self, seconds):
        box = []
        reader = threading.Thread(target=lambda: box.append(self.process.stdout.readline()), daemon=True)
        reader.start()
        reader.join(seconds)
        return box[0] if box else ""

    def get(self, path):
        try:
            with urllib.request.urlopen(self.url + path, timeout=30) as r:
                return r.status, r.headers.get("Content-Type", ""), r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.headers.get("Content-Type", ""), e.read()

    def stop(self):
        self.process.terminate()
        try:
            code = self.process.wait(15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = "killed"
        self.log.close()
        return code


def check(cond, what):
    if not cond:
        raise AssertionError(what)


def check_page_bytes(server, page_dir):
    for path, name, ctype in (("/", "index.html", "text/html"), ("/app.js", "app.js", "javascript"),
                              ("/app.css", "app.css", "text/css")):
        status, got_type, body = server.get(path)
        with open(os.path.join(page_dir, name), "rb") as f:
            want = f.read()
        check(status == 200 and ctype in got_type, f"GET {path}: {status} {got_type}")
        check(body == want, f"GET {path}: {len(body)} bytes differ from serve/page/{name} ({len(want)} bytes)")
    for path in ("/index.html.bak", "/../CMakeLists.txt", "/serve/page/app.js", "/etc/passwd"):
        status, _, _ = server.get(path)
        check(status == 404, f"GET {path}: want 404, got {status}")
    print("page bytes: /, /app.js, /app.css equal serve/page/; other paths 404")


def personal_pixels(png):
    width, height, ch, rows = browser_png.read_rgb(png)
    near = lambda px: all(abs(px[i] - PERSONAL_RGB[i]) <= 6 for i in range(3))  # noqa: E731
    return width, height, sum(1 for row in rows for x in range(0, width * ch, ch) if near(row[x:x + 3]))


def detection_labels(d):
    return d.js("return [...document.querySelectorAll('#detections button')].map(b => b.textContent)")


def run_browser(d, server, photo, shot_path):
    d.get(server.url + "/")
    d.wait_for("the page to load the model", "return document.querySelectorAll('#coarse option').length === 3 "
               "&& document.getElementById('status').textContent.startsWith('Ready')")
    d.send_keys("#file", photo)
    n = d.wait_for("detections", "return document.querySelectorAll('#detections button').length")
    check(d.js("return [document.getElementById('view').width, document.getElementById('view').height]")
          == [IMAGE_W, IMAGE_H], "the canvas is not in image pixels")
    check(not any("personal" in t and "fallback" not in t for t in detection_labels(d)), "personal before enrolling")
    print(f"detect: {n} detections, all fallback")

    # Drag a box around the mug; the page must turn viewport pixels into image pixels.
    rect = d.js("const r = document.getElementById('view').getBoundingClientRect(); return [r.left, r.top, r.width];")
    scale = rect[2] / IMAGE_W
    to_view = lambda x, y: (round(rect[0] + x * scale), round(rect[1] + y * scale))  # noqa: E731
    d.drag(to_view(*DRAG[:2]), to_view(*DRAG[2:]))
    box = [int(v) for v in d.js("return document.getElementById('box').value").split(",")]
    check(all(abs(b - w) <= 2 / scale + 1 for b, w in zip(box, DRAG)), f"dragged box {box}, want about {DRAG}")
    print(f"drag: box {box} in image pixels (canvas shown at {scale:.3f} CSS px per pixel)")

    # Name it and press Enter in the name field (the form submits).
    d.send_keys("#name", "my mug" + ENTER)
    d.wait_for("the personal name in the detection list",
               "return [...document.querySelectorAll('#detections button.personal')]"
               ".some(b => b.textContent.startsWith('my mug'))")
    check("1 support photo" in d.js("return document.getElementById('enroll-result').textContent"), "count 1")
    named = [t for t in detection_labels(d) if t.startswith("my mug")]
    print(f"enrol: {len(named)} detections now named, e.g. {named[0]!r}")
    png = d.screenshot()
    with open(shot_path, "wb") as f:
        f.write(png)
    width, height, orange = personal_pixels(png)
    check(width == 1280 and height >= 600, f"screenshot {width}x{height}, want 1280 wide")
    check(orange > 500, f"the screenshot shows no personal box ({orange} pixels of {PERSONAL_RGB})")
    print(f"screenshot: {shot_path} ({width}x{height}, {orange} pixels in the personal colour)")

    # A second support photo by keyboard-reachable buttons: select a detection, same name, Enter.
    d.click("#detections li:first-child button")
    d.clear("#name")
    d.send_keys("#name", "my mug" + ENTER)
    d.wait_for("the second support photo", "return document.getElementById('enroll-result').textContent"
               ".includes('2 support photos')")
    check(server_instances(server) == [("my mug", 2)], f"store after 2 enrols: {server_instances(server)}")

    # A bad name is refused in the page; nothing reaches the store.
    d.clear("#name")
    d.send_keys("#name", "../x" + ENTER)
    error = d.wait_for("the name error", "const e = document.getElementById('error'); return !e.hidden && e.textContent")
    check("/" in error, f"error text {error!r}")
    check(server_instances(server) == [("my mug", 2)], "a bad name changed the store")
    print(f"bad name: {error!r}")

    # Rename (Enter in the inline field), then delete (confirm) through the instance list.
    d.click("#instances button[aria-label='Rename my mug']")
    d.clear("#instances input")
    d.send_keys("#instances input", "travel mug" + ENTER)
    d.wait_for("the renamed instance", "return document.getElementById('instances').textContent.includes('travel mug')")
    check(server_instances(server) == [("travel mug", 2)], f"after rename: {server_instances(server)}")
    d.wait_for("detect after rename", "return [...document.querySelectorAll('#detections button.personal')]"
               ".some(b => b.textContent.startsWith('travel mug'))")
    d.click("#instances button[aria-label='Delete travel mug']")
    d.accept_alert()
    d.wait_for("the empty list", "return !document.getElementById('instances-empty').hidden")
    check(server_instances(server) == [], f"after delete: {server_instances(server)}")
    print("rename + delete: done through the page")


def server_instances(server):
    _, _, body = server.get("/api/instances")
    return [(i["name"], i["count"]) for i in json.loads(body)["instances"]]


def start_driver(chromedriver, chromium, tmp, log_path):
    """chromedriver and Chromium with TMPDIR inside the test's temp folder: Chromium's
    org.chromium.Chromium.* scratch folders, left in /tmp when it does not quit cleanly,
    go there and are removed with it."""
    browser_tmp = os.path.join(tmp, "browser-tmp")
    os.makedirs(browser_tmp)
    os.environ["TMPDIR"] = browser_tmp  # inherited by chromedriver and the Chromium it starts
    return Driver(chromedriver, chromium, os.path.join(tmp, "chromium-profile"), log_path)


def main():
    # ctest's timeout and a user's kill send SIGTERM: unwind, so that the finally below stops
    # the browser and the server and the temp folder goes.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--auxft", required=True, help="the auxft binary")
    ap.add_argument("--model-writer", required=True, help="serve_browser_model (tests/serve/browser_model.cpp)")
    ap.add_argument("--page-dir", required=True, help="serve/page/ (the bytes the server must send)")
    ap.add_argument("--out", required=True, help="folder for serve_browser.png and the logs")
    ap.add_argument("--no-browser", action="store_true", help="only the page-bytes check")
    a = ap.parse_args()
    chromium, chromedriver = find_browser()
    if not a.no_browser and not (chromium and chromedriver):
        print(f"SKIP: the browser test needs Debian's chromium and chromium-driver (found chromium={chromium}, "
              f"chromedriver={chromedriver}); install them: apt-get install chromium chromium-driver")
        return SKIP
    os.makedirs(a.out, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="auxft_browser_") as tmp:
        model, photo = os.path.join(tmp, "model.safetensors"), os.path.join(tmp, "mug.png")
        subprocess.run([a.model_writer, model], check=True)
        browser_png.write_rgb(photo, IMAGE_W, IMAGE_H, scene)
        server = Server(a.auxft, ["--model", model, "--store", os.path.join(tmp, "store.json"), "--port", "0",
                                  "--imgsz", "320", "--conf", "0.5", "--iou", "0.1", "--threads", "2"],
                        os.path.join(a.out, "serve_browser_server.log"))
        driver = None
        try:
            check_page_bytes(server, a.page_dir)
            if not a.no_browser:
                start = time.monotonic()
                driver = start_driver(chromedriver, chromium, tmp,
                                      os.path.join(a.out, "serve_browser_chromedriver.log"))
                run_browser(driver, server, photo, os.path.join(a.out, "serve_browser.png"))
                print(f"browser part: {time.monotonic() - start:.1f} s")
        finally:
            if driver:
                driver.quit()
            code = server.stop()
        check(code == 0, f"auxft serve exited with {code} on SIGTERM")
    print("PASS")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as e:  # one line naming the failed step, then the traceback for the log
        print(f"FAIL: {type(e).__name__}: {e}", file=sys.stderr)
        raise
