#!/usr/bin/env python3
"""Drives Debian's headless Chromium over the DevTools protocol for the panel tests.

Started by a Rust test, which sends one JSON command per line on standard input and
reads one JSON reply per line on standard output:

  {"op": "goto", "url": "..."}                      load a page
  {"op": "wait", "js": "expr", "timeout_s": 30}     poll until expr is truthy; its value
  {"op": "eval", "js": "expr"}                      evaluate; its value
  {"op": "click", "selector": "css"}                a real mouse click at the element's
                                                    centre (Input.dispatchMouseEvent)
  {"op": "screenshot", "path": "file.png"}          the page as a PNG
  {"op": "quit"}

A reply is {"ok": true, "value": ...} or {"ok": false, "error": "..."}. Chromium runs
with a fresh profile and without background networking (the machine has no internet).
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

import websocket  # PyPI websocket-client


class Browser:
    def __init__(self, binary):
        self.profile = tempfile.mkdtemp(prefix="hrc-cdp-")
        args = [
            binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-extensions", "--mute-audio", "--hide-scrollbars",
            "--user-data-dir=" + self.profile, "--remote-debugging-port=0", "--window-size=1400,1000",
            "about:blank",
        ]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = os.path.join(self.profile, "DevToolsActivePort")
        deadline = time.time() + 30
        while not os.path.exists(port_file) or os.path.getsize(port_file) == 0:
            if time.time() > deadline or self.proc.poll() is not None:
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = open(port_file).read().split()[0]
        with urllib.request.urlopen("http://127.0.0.1:%s/json/list" % port) as r:
            targets = json.load(r)
        page = next(t for t in targets if t["type"] == "page")
        self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=30, suppress_origin=True)
        self.next_id = 0
        self.call("Page.enable")
        self.call("Runtime.enable")

    def call(self, method, **params):
        self.next_id += 1
        me = self.next_id
        self.ws.send(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == me:
                if "error" in msg:
                    raise RuntimeError("%s: %s" % (method, msg["error"]))
                return msg.get("result", {})

    def evaluate(self, js):
        r = self.call("Runtime.evaluate", expression=js, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError("%s: %s" % (js, r["exceptionDetails"].get("text")))
        return r.get("result", {}).get("value")

    def goto(self, url):
        self.call("Page.navigate", url=url)
        deadline = time.time() + 30
        while self.evaluate("document.readyState") != "complete":
            if time.time() > deadline:
                raise RuntimeError("the page did not load")
            time.sleep(0.05)

    def wait(self, js, timeout_s):
        deadline = time.time() + timeout_s
        while True:
            v = self.evaluate(js)
            if v:
                return v
            if time.time() > deadline:
                raise RuntimeError("timed out after %.0f s waiting for %s" % (timeout_s, js))
            time.sleep(0.1)

    def click(self, selector):
        box = self.evaluate(
            "(() => { const e = document.querySelector(%s); if (!e) return null;"
            " e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect();"
            " return [r.left + r.width / 2, r.top + r.height / 2, e.disabled === true]; })()" % json.dumps(selector))
        if box is None:
            raise RuntimeError("no element %s" % selector)
        x, y, disabled = box
        if disabled:
            raise RuntimeError("%s is disabled" % selector)
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)
        return [x, y]

    def screenshot(self, path):
        import base64
        r = self.call("Page.captureScreenshot", format="png")
        with open(path, "wb") as f:
            f.write(base64.b64decode(r["data"]))
        return path

    def close(self):
        try:
            self.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            shutil.rmtree(self.profile, ignore_errors=True)


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "chromium"
    browser = Browser(binary)
    print(json.dumps({"ok": True, "value": "ready"}), flush=True)
    try:
        for line in sys.stdin:
            cmd = json.loads(line)
            op = cmd.get("op")
            try:
                if op == "quit":
                    print(json.dumps({"ok": True, "value": None}), flush=True)
                    break
                elif op == "goto":
                    value = browser.goto(cmd["url"])
                elif op == "wait":
                    value = browser.wait(cmd["js"], float(cmd.get("timeout_s", 30)))
                elif op == "eval":
                    value = browser.evaluate(cmd["js"])
                elif op == "click":
                    value = browser.click(cmd["selector"])
                elif op == "screenshot":
                    value = browser.screenshot(cmd["path"])
                else:
                    raise RuntimeError("unknown op %r" % op)
                print(json.dumps({"ok": True, "value": value}), flush=True)
            except Exception as e:  # the test reads the reason
                print(json.dumps({"ok": False, "error": str(e)}), flush=True)
    finally:
        browser.close()


if __name__ == "__main__":
    main()
