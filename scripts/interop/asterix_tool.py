"""Bridge to CroatiaControl's asterix-decoder for the interop tests.

  asterix_tool.py decode FILE     -> JSON: asterix.parse() of the file's bytes
  asterix_tool.py sample NAME     -> the path of a sample file shipped with asterix-decoder
"""
import json
import os
import sys

import asterix


def main():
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
