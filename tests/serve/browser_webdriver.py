"""A minimal W3C WebDriver client for chromedriver: plain HTTP + JSON through urllib.

Only what the browser test uses: a session with headless Chromium, navigation,
elements, keys, pointer actions, scripts, alerts and screenshots."""
import base64
import json
import socket
import subprocess
import time
import urllib.error
import urllib.request

ELEMENT = "element-6066-11e4-a52e-4f735466cecf"  # the W3C element reference key
ENTER = "\ue007"

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--window-size=1280,1100", "--hide-scrollbars",
]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class WebDriverError(RuntimeError):
    pass


class Driver:
    def __init__(self, chromedriver, chromium, user_data_dir, log_path):
        self.port = free_port()
        self.log = open(log_path, "wb")
        self.process = subprocess.Popen([chromedriver, f"--port={self.port}"], stdout=self.log, stderr=subprocess.STDOUT)
        self.base = f"http://127.0.0.1:{self.port}"
        self.session = None
        self._wait_ready(20.0)
        caps = {"browserName": "chrome", "goog:chromeOptions": {
            "binary": chromium, "args": CHROMIUM_FLAGS + [f"--user-data-dir={user_data_dir}"]}}
        value = self._call("POST", "/session", {"capabilities": {"alwaysMatch": caps}})
        self.session = value["sessionId"]

    def _wait_ready(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise WebDriverError(f"chromedriver exited with {self.process.returncode} (log: {self.log.name})")
            try:
                if self._call("GET", "/status").get("ready"):
                    return
            except (OSError, WebDriverError):
                pass
            time.sleep(0.1)
        raise WebDriverError(f"chromedriver not ready after {seconds} s (log: {self.log.name})")

    def _call(self, method, path, body=None, timeout=60):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return json.loads(r.read())["value"]
        except urllib.error.HTTPError as e:
            detail = json.loads(e.read() or b"{}").get("value", {})
            raise WebDriverError(f"{method} {path}: {detail.get('error')}: {detail.get('message', '')[:300]}") from None

    def _s(self, method, path, body=None):
        return self._call(method, f"/session/{self.session}{path}", body)

    # ---- the commands the test uses ----
    def get(self, url):
        self._s("POST", "/url", {"url": url})

    def find(self, css):
        return self._s("POST", "/element", {"using": "css selector", "value": css})[ELEMENT]

    def send_keys(self, css, text):
        self._s("POST", f"/element/{self.find(css)}/value", {"text": text})

    def click(self, css):
        self._s("POST", f"/element/{self.find(css)}/click", {})

    def clear(self, css):
        self._s("POST", f"/element/{self.find(css)}/clear", {})

    def js(self, script, *args):
        return self._s("POST", "/execute/sync", {"script": script, "args": list(args)})

    def drag(self, start, end, steps=5):
        """A mouse drag from start to end, viewport CSS pixels, through the Actions API."""
        moves = [{"type": "pointerMove", "duration": 0, "origin": "viewport", "x": start[0], "y": start[1]},
                 {"type": "pointerDown", "button": 0}]
        for i in range(1, steps + 1):
            x = round(start[0] + (end[0] - start[0]) * i / steps)
            y = round(start[1] + (end[1] - start[1]) * i / steps)
            moves.append({"type": "pointerMove", "duration": 50, "origin": "viewport", "x": x, "y": y})
        moves.append({"type": "pointerUp", "button": 0})
        self._s("POST", "/actions", {"actions": [
            {"type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"}, "actions": moves}]})
        self._s("DELETE", "/actions")

    def accept_alert(self):
        self._s("POST", "/alert/accept", {})

    def screenshot(self):
        return base64.b64decode(self._s("GET", "/screenshot"))

    def wait_for(self, what, script, *args, seconds=30.0):
        """Polls a script until it returns something truthy; fails naming `what` and the last value."""
        deadline, value = time.monotonic() + seconds, None
        while time.monotonic() < deadline:
            value = self.js(script, *args)
            if value:
                return value
            time.sleep(0.1)
        raise WebDriverError(f"timed out after {seconds} s waiting for {what} (last: {value!r})")

    def quit(self):
        try:
            if self.session:
                self._call("DELETE", f"/session/{self.session}", timeout=20)
        except (OSError, WebDriverError):
            pass
        finally:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
            self.log.close()
