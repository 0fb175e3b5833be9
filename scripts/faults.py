#!/usr/bin/env python3
"""Socket-level fault clients for scripts/loadtest.sh (loopback only). Each prints one line
and exits 1 when its limit breaks.

  faults.py herd ADDR N         N clients at once ask one new atmosphere: every answer 200
  faults.py probe ADDR SECONDS  /healthz every 50 ms: p99 <= 50 ms
  faults.py slowloris ADDR N    N half-sent heads; /healthz answers meanwhile, heads closed
  faults.py idle ADDR N         N silent connections; /healthz answers (200) within 15 s
  faults.py slowreaders ADDR N  N clients ask a 4096-wide EXR and never read
  faults.py distinctreaders ADDR N  N clients ask N different 4096-wide EXRs and never read:
                                every answer 200 or 503, /healthz answers
"""
import json, socket, sys, threading, time

def split(addr):
    h, p = addr.rsplit(":", 1)
    assert h == "127.0.0.1", "loopback only"
    return h, int(p)

def request(addr, method, path, body=None, timeout=120):
    s = socket.create_connection(split(addr), timeout=timeout)
    data = body.encode() if body else b""
    head = f"{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Length: {len(data)}\r\n"
    if body:
        head += "Content-Type: application/json\r\n"
    s.sendall(head.encode() + b"\r\n" + data)
    out = b""
    while True:
        try:
            c = s.recv(65536)
        except socket.timeout:
            break
        if not c:
            break
        out += c
    s.close()
    try:
        return int(out.split(b" ", 2)[1])
    except Exception:
        return 0

def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(len(xs) * p))] if xs else float("nan")

def healthz_ms(addr, timeout=15):
    t0 = time.time()
    st = request(addr, "GET", "/healthz", timeout=timeout)
    return st, (time.time() - t0) * 1e3

def herd(addr, n):
    body = json.dumps({"atmosphere": {"preset": "rayleigh-only"},
                       "quality": "draft", "sun": {"zenith_deg": 45}, "views": [{"zenith_deg": 10}]})
    res = [None] * n
    def one(i):
        t0 = time.time(); res[i] = (request(addr, "POST", "/v1/radiance", body), time.time() - t0)
    ts = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    [t.start() for t in ts]; [t.join() for t in ts]
    st = [r[0] for r in res]; lat = [r[1] * 1e3 for r in res]
    print(f"cold herd: {n} requests, statuses {sorted(set(st))}, p50 {pct(lat,.5):.0f} ms p99 {pct(lat,.99):.0f} ms max {max(lat):.0f} ms")
    return all(s == 200 for s in st)

def probe(addr, seconds):
    lat, bad = [], 0
    end = time.time() + seconds
    while time.time() < end:
        st, ms = healthz_ms(addr)
        lat.append(ms); bad += st != 200
        time.sleep(0.05)
    ok = bad == 0 and pct(lat, .99) <= 50
    print(f"{'ok' if ok else 'FAIL'} healthz during flood: {len(lat)} probes, non-200 {bad}, p50 {pct(lat,.5):.1f} ms p99 {pct(lat,.99):.1f} ms max {max(lat):.1f} ms")
    return ok

def hold(addr, n, first):
    socks = []
    for _ in range(n):
        try:
            s = socket.create_connection(split(addr), timeout=5)
            if first:
                s.sendall(first)
            socks.append(s)
        except OSError:
            break
    return socks

def closed_count(socks):
    n = 0
    for s in socks:
        s.setblocking(False)
        try:
            if s.recv(1 << 16) == b"":
                n += 1
            else:
                n += 1  # an answer (a 503 at the cap, or an error) then a close
        except BlockingIOError:
            pass
        except OSError:
            n += 1
    return n

def slowloris(addr, n):
    socks = hold(addr, n, b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-a: ")
    lat = []
    t_end = time.time() + 4
    bad = 0
    while time.time() < t_end:
        st, ms = healthz_ms(addr); lat.append(ms); bad += st != 200; time.sleep(0.1)
    time.sleep(1)
    closed = closed_count(socks)
    ok = closed == len(socks)
    print(f"slowloris: {len(socks)} half heads, {closed} closed by the server; healthz non-200 {bad} of {len(lat)} (at the cap: 503 at once), p99 {pct(lat,.99):.1f} ms max {max(lat):.1f} ms")
    [s.close() for s in socks]
    return ok and max(lat) < 1000

def idle(addr, n):
    socks = hold(addr, n, None)
    t0 = time.time()
    while True:
        st, ms = healthz_ms(addr)
        if st == 200:
            break
        if time.time() - t0 > 15:
            print(f"idle: {len(socks)} idle connections; /healthz not 200 within 15 s"); return False
        time.sleep(0.1)
    waited = time.time() - t0
    time.sleep(6)
    closed = closed_count(socks)
    print(f"idle: {len(socks)} idle connections; /healthz 200 after {waited*1e3:.0f} ms; {closed} idle closed by the server within 6 s")
    [s.close() for s in socks]
    return closed == len(socks)

def slowreaders(addr, n):
    path = "/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=4096&format=exr"
    socks = []
    for _ in range(n):
        s = socket.create_connection(split(addr), timeout=5)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
        socks.append(s)
    time.sleep(25)
    st, ms = healthz_ms(addr)
    print(f"slow readers: {n} clients of a 4096-wide EXR, never reading; /healthz {st} in {ms:.1f} ms")
    [s.close() for s in socks]
    return st == 200

def distinctreaders(addr, n):
    socks = []
    for i in range(n):
        path = f"/v1/envmap?preset=earth&sun_zenith_deg={30 + i * 0.5}&width=4096&format=exr&quality=draft"
        s = socket.create_connection(split(addr), timeout=60)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
        socks.append(s)
    time.sleep(25)
    st, ms = healthz_ms(addr)
    statuses = {}
    for s in socks:
        try:
            line = s.recv(12)
            code = int(line.split(b" ")[1]) if line.startswith(b"HTTP/1.1 ") else 0
        except Exception:
            code = 0
        statuses[code] = statuses.get(code, 0) + 1
        s.close()
    print(f"distinct slow readers: {n} clients of different 4096-wide EXRs, never reading: "
          f"answers {dict(sorted(statuses.items()))}; /healthz {st} in {ms:.1f} ms")
    return st == 200 and set(statuses) <= {200, 503}

if __name__ == "__main__":
    what, addr = sys.argv[1], sys.argv[2]
    arg = int(sys.argv[3])
    ok = {"herd": herd, "probe": probe, "slowloris": slowloris, "idle": idle, "slowreaders": slowreaders, "distinctreaders": distinctreaders}[what](addr, arg)
    sys.exit(0 if ok else 1)
