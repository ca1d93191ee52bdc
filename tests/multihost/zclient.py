"""A bare Zenoh client for the security tests (what an intruder or a credentialed peer can do).

    python -m tests.multihost.zclient CONFIG.json5 sub KEY SECONDS   -> {"received": n, "payloads": [...]}
    python -m tests.multihost.zclient CONFIG.json5 pub KEY N TEXT    -> {"sent": n}
"""

from __future__ import annotations

import json
import sys
import time

import zenoh


def main() -> int:
    config, verb, key = sys.argv[1:4]
    try:
        session = zenoh.open(zenoh.Config.from_file(config))
    except Exception as exc:  # noqa: BLE001 - report any refusal
        print(json.dumps({"error": str(exc)}), flush=True)
        return 1
    try:
        if verb == "sub":
            got: list[str] = []
            sub = session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes().decode()))
            print(json.dumps({"ready": True}), flush=True)
            time.sleep(float(sys.argv[4]))
            sub.undeclare()
            print(json.dumps({"received": len(got), "payloads": sorted(set(got))}), flush=True)
        else:
            time.sleep(1.0)  # let routes settle
            n, text = int(sys.argv[4]), sys.argv[5]
            for _ in range(n):
                session.put(key, text)
                time.sleep(0.02)
            time.sleep(0.5)
            print(json.dumps({"sent": n}), flush=True)
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
