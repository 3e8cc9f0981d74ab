"""A TAK client (pytak) that prints every CoT event it receives as a JSON line.

    tak_client.py URL [CA CERT KEY]

Connects with pytak's own protocol factory (tcp:// or tls:// with a client certificate),
reads the stream, and prints {"rx": wall time, "uid", "type", "how", "time", "start",
"stale", "lat", "lon", "hae", "callsign", "links", "gswarm"} per event, parsed by the
standard library's XML parser (not ours). When the server goes away it says so
({"disconnected": wall time}) and connects again every 50 ms ({"connected": wall time}).
"""
import asyncio
import configparser
import json
import sys
import time
import xml.etree.ElementTree as ET

import pytak


def say(obj):
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def event(xml_bytes):
    e = ET.fromstring(xml_bytes)
    p = e.find("point")
    d = e.find("detail")
    out = {k: e.get(k) for k in ("uid", "type", "how", "time", "start", "stale")}
    out["rx"] = time.time()
    if p is not None:
        out.update(lat=float(p.get("lat")), lon=float(p.get("lon")), hae=float(p.get("hae")))
    if d is not None:
        c = d.find("contact")
        out["callsign"] = c.get("callsign") if c is not None else None
        out["links"] = [dict(l.attrib) for l in d.findall("link")]
        g = d.find("__gswarm")
        out["gswarm"] = dict(g.attrib) if g is not None else None
        r = d.find("remarks")
        out["remarks"] = r.text if r is not None else None
    return out


async def session(cfg):
    reader, writer = await pytak.protocol_factory(cfg)
    say({"connected": time.time()})
    buf = b""
    while True:
        data = await reader.read(65536)
        if not data:
            raise ConnectionError("closed")
        buf += data
        while b"</event>" in buf:
            one, buf = buf.split(b"</event>", 1)
            start = one.find(b"<event")
            if start >= 0:
                say(event(one[start:] + b"</event>"))


async def main():
    cfg = configparser.ConfigParser()
    cfg["c"] = {"COT_URL": sys.argv[1]}
    if len(sys.argv) == 5:
        cfg["c"].update(
            PYTAK_TLS_CLIENT_CAFILE=sys.argv[2],
            PYTAK_TLS_CLIENT_CERT=sys.argv[3],
            PYTAK_TLS_CLIENT_KEY=sys.argv[4],
        )
    while True:
        try:
            await session(cfg["c"])
        except (OSError, ConnectionError, asyncio.IncompleteReadError):
            say({"disconnected": time.time()})
            await asyncio.sleep(0.05)


asyncio.run(main())
