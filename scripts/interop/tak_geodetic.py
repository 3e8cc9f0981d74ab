"""East/north/up of a site's origin to WGS84, by pymap3d (independent of our geodesy).

    tak_geodetic.py LAT0 LON0 H0 < [[e, n, u], ...] (JSON)   ->   [[lat, lon, h], ...]
"""
import json
import sys

import pymap3d

lat0, lon0, h0 = (float(x) for x in sys.argv[1:4])
points = json.load(sys.stdin)
print(json.dumps([list(pymap3d.enu2geodetic(e, n, u, lat0, lon0, h0)) for e, n, u in points]))
