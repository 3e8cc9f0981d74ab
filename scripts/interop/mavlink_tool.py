"""Bridge to pymavlink (MAVLink 2, common dialect) for the interop tests.

  mavlink_tool.py decode KEY FILE     -> JSON {"messages": [...], "bad_signature": n, "unsigned": n}
  mavlink_tool.py encode KEY FILE     -> writes signed telemetry frames (KEY "none": unsigned)
  mavlink_tool.py vehicle KEY PORT    -> a vehicle on 127.0.0.1:PORT that takes a mission upload,
                                         then prints the items it received as JSON
KEY is 64 hex digits, or "none".
"""
import json
import os
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as m2  # noqa: E402


def link(key, system=1):
    mav = m2.MAVLink(None, srcSystem=system, srcComponent=1)
    mav.robust_parsing = True
    if key != "none":
        mav.signing.secret_key = bytes.fromhex(key)
        mav.signing.link_id = 0
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100000)
        mav.signing.allow_unsigned_callback = None
    return mav


def fields(msg):
    d = msg.to_dict()
    d["signed"] = bool(getattr(msg, "_signed", False))
    return d


def decode(key, path):
    mav = link(key)
    data = open(path, "rb").read()
    out = []
    for b in data:
        m = mav.parse_char(bytes([b]))
        if m is not None and m.get_type() != "BAD_DATA":
            out.append(fields(m))
    print(json.dumps({"messages": out, "bad_signature": mav.signing.badsig_count,
                      "unsigned": mav.signing.unsigned_count}))


def encode(key, path):
    mav = link(key, system=7)
    msgs = [
        m2.MAVLink_heartbeat_message(m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                     m2.MAV_MODE_FLAG_SAFETY_ARMED | m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                     4, m2.MAV_STATE_ACTIVE, 3),
        m2.MAVLink_global_position_int_message(123456, 437712345, 103456789, 151000, 120500, -150, 320, -10, 27350),
        m2.MAVLink_sys_status_message(0, 0, 0, 250, 15870, 1230, 64, 0, 0, 0, 0, 0, 0),
        m2.MAVLink_command_ack_message(m2.MAV_CMD_COMPONENT_ARM_DISARM, m2.MAV_RESULT_ACCEPTED),
        m2.MAVLink_mission_ack_message(255, 0, m2.MAV_MISSION_ACCEPTED),
    ]
    with open(path, "wb") as f:
        for m in msgs:
            f.write(m.pack(mav))


def vehicle(key, port):
    mav = link(key, system=7)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", int(port)))
    s.settimeout(10)
    print(json.dumps({"ready": True}), flush=True)
    items, count, peer = {}, None, None
    while True:
        data, peer = s.recvfrom(2048)
        for b in data:
            m = mav.parse_char(bytes([b]))
            if m is None or m.get_type() == "BAD_DATA":
                continue
            t = m.get_type()
            if t == "MISSION_COUNT":
                count = m.count
            elif t == "MISSION_ITEM_INT":
                items[m.seq] = fields(m)
            else:
                continue
            if count is not None and len(items) < count:
                req = m2.MAVLink_mission_request_int_message(255, 0, len(items), 0)
                s.sendto(req.pack(mav), peer)
            elif count is not None:
                ack = m2.MAVLink_mission_ack_message(255, 0, m2.MAV_MISSION_ACCEPTED, 0)
                s.sendto(ack.pack(mav), peer)
                print(json.dumps({"items": [items[k] for k in sorted(items)],
                                  "bad_signature": mav.signing.badsig_count}), flush=True)
                return


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "decode":
        decode(sys.argv[2], sys.argv[3])
    elif cmd == "encode":
        encode(sys.argv[2], sys.argv[3])
    elif cmd == "vehicle":
        vehicle(sys.argv[2], sys.argv[3])
    else:
        sys.exit("unknown command " + cmd)
