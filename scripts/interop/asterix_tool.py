"""Bridge to CroatiaControl's asterix-decoder for the interop tests.

  asterix_tool.py decode FILE     -> JSON: asterix.parse() of the file's bytes
  asterix_tool.py sample NAME     -> the path of a sample file shipped with asterix-decoder
  asterix_tool.py captures        -> JSON: every datagram of every sample capture shipped
                                     with asterix-decoder (a .raw file is one datagram; a
                                     .pcap's UDP payloads, Ethernet II / IPv4), as
                                     {file, index, hex, records: asterix.parse(datagram)}
"""
import json
import os
import struct
import sys

import asterix


def udp_payloads(data):
    """The UDP payloads of a classic pcap of Ethernet II / IPv4 frames."""
    magic = struct.unpack("<I", data[:4])[0]
    order = "<" if magic in (0xA1B2C3D4, 0xA1B23C4D) else ">"
    link = struct.unpack(order + "I", data[20:24])[0]
    if link != 1:
        sys.exit("pcap link type %d is not Ethernet" % link)
    p, out = 24, []
    while p + 16 <= len(data):
        incl = struct.unpack(order + "I", data[p + 8:p + 12])[0]
        frame = data[p + 16:p + 16 + incl]
        p += 16 + incl
        if struct.unpack(">H", frame[12:14])[0] != 0x0800:
            continue
        ip = frame[14:]
        if ip[9] != 17:
            continue
        udp = ip[(ip[0] & 15) * 4:]
        out.append(udp[8:struct.unpack(">H", udp[4:6])[0]])
    return out


def captures():
    folder = os.path.join(os.path.dirname(asterix.__file__), "sample_data")
    out = []
    for name in sorted(os.listdir(folder)):
        with open(os.path.join(folder, name), "rb") as f:
            data = f.read()
        if name.endswith(".pcap"):
            datagrams = udp_payloads(data)
        elif name.endswith(".raw"):
            datagrams = [data]
        else:
            continue
        for i, d in enumerate(datagrams):
            out.append({"file": name, "index": i, "hex": d.hex(),
                        "records": asterix.parse(d)})
    return out


def main():
    if sys.argv[1:] == ["captures"]:
        print(json.dumps(captures(), default=str))
        return
    cmd, arg = sys.argv[1], sys.argv[2]
    if cmd == "decode":
        with open(arg, "rb") as f:
            data = f.read()
        print(json.dumps(asterix.parse(data), default=str))
    elif cmd == "sample":
        print(os.path.join(os.path.dirname(asterix.__file__), "sample_data", arg))
    else:
        sys.exit("unknown command " + cmd)


if __name__ == "__main__":
    main()
