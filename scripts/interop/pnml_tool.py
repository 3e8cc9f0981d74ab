"""Reads a PNML file with pm4py (an independent PNML implementation) and prints the net it
understood as JSON: place names, transition names, arcs with weights."""
import json
import sys

import warnings

warnings.simplefilter("ignore")
# pm4py prints a licence banner on stderr when imported from a script; this flag (which it
# checks) keeps the test's output to what the test says.
sys._pm4py_welcome_shown = True
import pm4py  # noqa: E402

net, initial, final = pm4py.read_pnml(sys.argv[1])
print("PNML-JSON " + json.dumps({
    "name": net.name,
    "places": sorted(p.name for p in net.places),
    "transitions": sorted((t.label or t.name) for t in net.transitions),
    "arcs": sorted(
        [getattr(a.source, "label", None) or a.source.name,
         getattr(a.target, "label", None) or a.target.name,
         a.weight]
        for a in net.arcs
    ),
}))
