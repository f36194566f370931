"""The peer of benches/ingest_vs_rosbags.rs: read a bag with rosbags and decode every message,
as a user would without lfdpipe. Prints one JSON line: messages, bytes of payload, seconds."""

import json
import sys
import time
from pathlib import Path

from rosbags.highlevel import AnyReader

path = Path(sys.argv[1])
t0 = time.perf_counter()
n = 0
payload = 0
with AnyReader([path]) as reader:
    for conn, _t, raw in reader.messages():
        reader.deserialize(raw, conn.msgtype)
        n += 1
        payload += len(raw)
print(json.dumps({"messages": n, "payload_bytes": payload, "seconds": time.perf_counter() - t0}))
