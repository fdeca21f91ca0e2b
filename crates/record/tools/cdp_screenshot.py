"""Screenshot the Rerun web viewer in headless Chromium over the DevTools Protocol.

Usage: cdp_screenshot.py URL OUT.png [WIDTHxHEIGHT] [TIME_FRACTION]
Needs: `chromium` on PATH (or $CHROMIUM) and the Python package websocket-client.

It waits until the viewer has loaded and rendered the recording (two screenshots
10 s apart are identical, 30 s at least), hides the side panels, collapses the time panel,
pauses playback and puts the time cursor at TIME_FRACTION of the timeline
(default 0.03; 1 keeps the end), then takes the screenshot. The click
positions are for the 0.36 viewer's layout and are relative to the window size.
"""
import base64, hashlib, json, os, subprocess, sys, time, urllib.request
import websocket

url, out = sys.argv[1], sys.argv[2]
W, H = (int(v) for v in (sys.argv[3] if len(sys.argv) > 3 else "1600x1000").split("x"))
fraction = float(sys.argv[4]) if len(sys.argv) > 4 else 0.03
max_wait = float(os.environ.get("MAX_WAIT", "300"))
port = int(os.environ.get("CDP_PORT", "9333"))

chrome = subprocess.Popen([
    os.environ.get("CHROMIUM", "chromium"), "--headless=new", "--no-sandbox",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
    f"--window-size={W},{H}", f"--remote-debugging-port={port}",
    "--remote-allow-origins=*", "about:blank"],
    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    for _ in range(150):
        try:
            targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json"))
            page = next(t for t in targets if t["type"] == "page")
            break
        except Exception:
            time.sleep(0.2)
    else:
        sys.exit("chromium's DevTools endpoint did not come up")
    ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=120)
    next_id = 0

    def call(method, **params):
        global next_id
        next_id += 1
        ws.send(json.dumps({"id": next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(ws.recv())
            if reply.get("id") == next_id:
                return reply.get("result", {})

    def shot():
        return call("Page.captureScreenshot", format="png")["data"]

    def click(x, y):
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="none" if kind == "mouseMoved" else "left",
                 clickCount=0 if kind == "mouseMoved" else 1)
            time.sleep(0.3)
        time.sleep(3)  # the software renderer draws a few frames a second

    call("Emulation.setDeviceMetricsOverride", width=W, height=H, deviceScaleFactor=1, mobile=False)
    call("Page.navigate", url=url)
    start, previous = time.time(), None
    while True:
        time.sleep(10)
        current = hashlib.sha1(shot().encode()).hexdigest()
        print(f"{time.time() - start:4.0f} s: screenshot {current[:8]}", file=sys.stderr, flush=True)
        if current == previous and time.time() - start > 30:
            break
        if time.time() - start > max_wait:
            sys.exit(f"the viewer was still changing after {max_wait:.0f} s (MAX_WAIT)")
        previous = current
    click(W - 77, 14)  # toggle the left panel (sources, blueprint) off
    click(W - 20, 14)  # toggle the selection panel off
    click(W - 48, 14)  # collapse the time panel to one bar
    for kind in ("keyDown", "keyUp"):  # Space: pause playback
        call("Input.dispatchKeyEvent", type=kind, key=" ", code="Space", windowsVirtualKeyCode=32)
    time.sleep(2)
    if fraction < 1:  # the collapsed time bar spans x = 294 .. W - 108 at y = H - 14
        click(round(294 + fraction * (W - 108 - 294)), H - 14)
    time.sleep(10)
    data = shot()
    if data != shot():
        print("warning: the view still changes (is playback paused?)", file=sys.stderr)
    with open(out, "wb") as f:
        f.write(base64.b64decode(data))
    print(f"wrote {out} after {time.time() - start:.0f} s", file=sys.stderr)
finally:
    chrome.terminate()
    chrome.wait()
