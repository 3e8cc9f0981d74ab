"""Bridge to onvif-m-producer for the interop tests: prints {"xml": ..., "frames": [...]},
a tt:MetadataStream it generated and the detections it was given."""
import json
from datetime import datetime, timezone

from onvif_m.metadata import build_frame, build_payload
from onvif_m.model import BoundingBox, ClassCandidate, DetectedObject
from onvif_m.onvif_xml import to_xml_string

frames, expected = [], []
for k in range(3):
    t = datetime(2026, 12, 13, 2, 30, k, 250000, tzinfo=timezone.utc)
    objs = [
        DetectedObject(object_id=10 * k + 1, bbox=BoundingBox(-0.2, 0.3, 0.1, -0.1),
                       classes=[ClassCandidate("UAV", 0.86), ClassCandidate("Animal", 0.1)]),
        DetectedObject(object_id=10 * k + 2, bbox=BoundingBox(0.5, 0.9, 0.7, 0.6),
                       classes=[ClassCandidate("Animal", 0.7)], center_of_gravity=(0.6, 0.75)),
    ]
    frames.append(build_frame(t, "eo/uav-2", objs))
    expected.append({"utc": t.timestamp(), "objects": [
        {"id": str(o.object_id), "classes": [[c.type, c.likelihood] for c in o.classes],
         "bbox": [o.bbox.left, o.bbox.top, o.bbox.right, o.bbox.bottom]} for o in objs]})
print(json.dumps({"xml": to_xml_string(build_payload(frames)), "frames": expected}))
