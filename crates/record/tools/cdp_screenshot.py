"""Screenshot a page in headless Chromium after waiting real time (Chrome DevTools Protocol)."""
import base64, json, subprocess, sys, time, urllib.request
import websocket

url, out, wait_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
width, height = (int(x) for x in (sys.argv[4] if len(sys.argv) > 4 else "1600x1000").split("x"))
port = 9333
proc = subprocess.Popen([
    "chromium", "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--enable-webgl",
    f"--window-size={width},{height}", f"--remote-debugging-port={port}",
    "--remote-allow-origins=*", "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
try:
    for _ in range(100):
        try:
            targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json"))
            page = next(t for t in targets if t["type"] == "page")
            break
        except Exception:
            time.sleep(0.2)
    ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=120)
    msg_id = 0
    def call(method, **params):
        global msg_id
        msg_id += 1
        ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            reply = json.loads(ws.recv())
            if reply.get("id") == msg_id:
                return reply
    call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
    call("Page.navigate", url=url)
    time.sleep(wait_s)
    shot = call("Page.captureScreenshot", format="png")
    open(out, "wb").write(base64.b64decode(shot["result"]["data"]))
    print(f"wrote {out}")
finally:
    proc.terminate()
    proc.wait()
