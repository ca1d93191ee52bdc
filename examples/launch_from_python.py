"""Launch a scenario live from Python (agent processes over Zenoh) and read its report.json.

    python examples/launch_from_python.py [RUNDIR]
"""

import json
import sys
import tempfile
from pathlib import Path

from agents.cli import main as zennet

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    rundir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp()) / "ring"
    code = zennet(["launch", str(ROOT / "configs" / "ch3_ring5.toml"), "-o", str(rundir), "--duration", "3",
                   "--rerun", "off", "-q"])
    report = json.loads((rundir / "report.json").read_text())
    print(f"exit code {code}: verified {report['verified']}, late ticks {report['late_ticks']}, "
          f"delay error p99 {report['delay_error_ms']['p99']:.3f} ms, fidelity {report['fidelity_deviation']:.4f}")
    print(f"the run is in {rundir}")


if __name__ == "__main__":
    main()
