#!/usr/bin/env python3
"""MAVSDK (the C++ library, through its native Python binding `mavsdk` >= 4) on both ends of
our MAVLink links, for crates/wire/tests/mavsdk.rs. Loopback only.

  client PORT [SECONDS]
      A ground station: listens on udpin://127.0.0.1:PORT, takes the first autopilot that
      appears, reads its telemetry (position, flight mode, battery) and downloads its
      mission, item for item. Prints one JSON object.
  vehicle PORT [SECONDS [SYSID]]
      A vehicle: an autopilot server component (system SYSID, default 1) on
      udpin://127.0.0.1:PORT with MAVSDK's
      mission_raw_server and telemetry_server plugins. Prints {"ready": true}, then one JSON
      line per mission uploaded to it (its items as the library received them), while it
      publishes a fixed position and battery state twice a second, until SECONDS pass or
      stdin closes.
"""
import json
import math
import sys
import threading
import time

from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk


def item_json(i):
    return {
        "seq": i.seq,
        "frame": i.frame,
        "command": i.command,
        "current": i.current,
        "autocontinue": i.autocontinue,
        "param1": i.param1,
        "param2": i.param2,
        "param3": i.param3,
        "param4": i.param4,
        "x": i.x,
        "y": i.y,
        "z": i.z,
        "mission_type": i.mission_type,
    }


def finite(x):
    return x if isinstance(x, (int, float)) and math.isfinite(x) else None


def connect(port, component, sysid=None):
    config = Configuration.create_with_component_type(component)
    if sysid is not None:
        config.system_id = sysid
    m = Mavsdk(config)
    url = f"udpin://127.0.0.1:{port}"
    result = m.add_any_connection(url)
    if result != ConnectionResult.SUCCESS:
        print(json.dumps({"error": f"connection {url}: {result!r}"}), flush=True)
        sys.exit(1)
    return m


def client(port, seconds):
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    m = connect(port, ComponentType.GROUND_STATION)
    system = m.first_autopilot(seconds)
    if system is None:
        print(json.dumps({"error": "no autopilot appeared"}), flush=True)
        return
    telemetry = Telemetry(system)
    out = {
        "system_id": system.get_system_id(),
        "has_autopilot": system.has_autopilot(),
        "connected": system.is_connected(),
        "vehicle_type": system.vehicle_type().name,
        "autopilot_type": system.autopilot_type().name,
    }
    # The binding's getters return the latest value received; wait until each has arrived.
    deadline = time.time() + seconds
    pos = bat = None
    while time.time() < deadline:
        pos, bat = telemetry.position(), telemetry.battery()
        if finite(pos.latitude_deg) is not None and finite(bat.remaining_percent) is not None:
            break
        time.sleep(0.1)
    out["position"] = {
        "latitude_deg": finite(pos.latitude_deg),
        "longitude_deg": finite(pos.longitude_deg),
        "relative_altitude_m": finite(pos.relative_altitude_m),
        "absolute_altitude_m": finite(pos.absolute_altitude_m),
    }
    out["battery"] = {
        "remaining_percent": finite(bat.remaining_percent),
        "voltage_v": finite(bat.voltage_v),
    }
    out["flight_mode"] = telemetry.flight_mode().name
    out["armed"] = telemetry.armed()
    try:
        out["mission"] = [item_json(i) for i in MissionRaw(system).download_mission()]
    except Exception as e:  # the library's typed error, reported rather than raised
        out["mission_error"] = str(e)
    try:
        from mavsdk.plugins.mission_raw import MissionItem

        # A well-formed one-waypoint plan (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT).
        plan = [
            MissionItem(
                seq=0, frame=6, command=16, current=1, autocontinue=1,
                x=437000000, y=103000000, z=50.0,
            )
        ]
        MissionRaw(system).upload_mission(plan)
        out["upload"] = "accepted"
    except Exception as e:
        out["upload"] = str(e)
    print(json.dumps(out), flush=True)
    m.destroy()


def vehicle(port, seconds, sysid=1):
    from mavsdk.plugins.mission_raw_server import MissionRawServer
    from mavsdk.plugins.telemetry_server import (
        Battery,
        Heading,
        Position,
        TelemetryServer,
        VelocityNed,
    )

    m = connect(port, ComponentType.AUTOPILOT, sysid)
    server = m.server_component()
    missions = MissionRawServer(server)
    telemetry = TelemetryServer(server)
    lock = threading.Lock()

    def incoming(result, plan, _ud):
        with lock:
            print(
                json.dumps(
                    {
                        "result": result.name,
                        "items": [item_json(i) for i in plan.mission_items],
                    }
                ),
                flush=True,
            )

    missions.subscribe_incoming_mission(incoming)
    closed = threading.Event()

    def watch_stdin():
        sys.stdin.read()
        closed.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    with lock:
        print(json.dumps({"ready": True}), flush=True)
    deadline = time.time() + seconds
    while time.time() < deadline and not closed.is_set():
        telemetry.publish_position(
            Position(43.7012345, 10.3054321, 61.5, 61.5),
            VelocityNed(1.25, -0.5, 0.0),
            Heading(87.5),
        )
        # The server plugin takes the remaining charge as a fraction despite the field's
        # name (it multiplies by 100 into BATTERY_STATUS.battery_remaining).
        telemetry.publish_battery(Battery(15.2, 0.73))
        time.sleep(0.5)
    m.destroy()


if __name__ == "__main__":
    mode, port = sys.argv[1], int(sys.argv[2])
    seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 20.0
    if mode == "vehicle":
        vehicle(port, seconds, int(sys.argv[4]) if len(sys.argv) > 4 else 1)
    else:
        client(port, seconds)
