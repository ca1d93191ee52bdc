"""Collecting a split run into the primary launcher's run directory.

A run split across launchers (``--only-agents``, ``--join``) writes each agent's files on the host
that ran it. A joining launcher serves its agents' files (``zennet/<run>/files/<launcher>/...``):
until its agents have ended it answers "not ready", then with a manifest (agents, file names,
SHA-256) and the files. The primary launcher, once its own agents have ended, asks until every
other agent's files are in (or nobody answers, or a timeout), checks every file against the
manifest and writes it into its own run directory, so that the run verifies there as a whole.
Nothing is moved: the joining host keeps its copy. File names from the network are accepted only
as ``agent-<i>[.r<segment>].(mcap|json|log)`` of an agent the primary did not run itself.
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
import time
from pathlib import Path

from zennet import keys

#: the files of one agent, all its processes (:func:`agents.recording.segment_name`): agent-3.mcap,
#: agent-3.json, agent-3.log, and after a restart agent-3.r1.mcap, agent-3.r1.json, ...
FILE_NAME = re.compile(r"agent-(\d+)(?:\.r\d+)?\.(?:mcap|json|log)")
NOBODY_S = 10.0  # no joining launcher answered for this long: nobody is serving
COLLECT_TIMEOUT_S = 60.0  # joiners answered but were not ready (their agents still ran) for this long
SERVE_TIMEOUT_S = 120.0  # a joining launcher waits this long for the primary to collect


def agent_files(rundir: Path, agents: list[int]) -> list[Path]:
    """Every file of these agents in the run directory (all segments)."""
    return sorted(p for i in agents for p in rundir.glob(f"agent-{i}.*") if FILE_NAME.fullmatch(p.name))


class FileServer:
    """A joining launcher's queryable for its agents' files; :meth:`ready` once they have ended."""

    def __init__(self, session, run_id: str, rundir: Path, agents: list[int]) -> None:
        self.run_id, self.rundir, self.agents = run_id, rundir, list(agents)
        self.launcher = f"agents-{'-'.join(map(str, self.agents))}"
        self._ready = threading.Event()
        self.served = threading.Event()  # answered once with the files
        self._queryable = session.declare_queryable(keys.run_files(run_id, self.launcher), self._on_query)

    def ready(self) -> None:
        self._ready.set()

    def _on_query(self, query) -> None:
        manifest = {"agents": self.agents, "ready": self._ready.is_set(), "files": {}}
        files = agent_files(self.rundir, self.agents) if self._ready.is_set() else []
        data = {}
        for p in files:
            try:
                data[p.name] = p.read_bytes()
            except OSError:
                continue
            manifest["files"][p.name] = hashlib.sha256(data[p.name]).hexdigest()
        query.reply(keys.run_files(self.run_id, self.launcher, "manifest"), json.dumps(manifest).encode())
        for name, blob in data.items():
            query.reply(keys.run_files(self.run_id, self.launcher, name), blob)
        if self._ready.is_set():
            self.served.set()

    def close(self) -> None:
        self._queryable.undeclare()


def collect(session, run_id: str, rundir: Path, expected: set[int], say) -> dict:
    """Ask the joining launchers for the files of the ``expected`` agents and write them into
    ``rundir``. Returns ``{"agents": collected, "missing": ids, "files": names written, "rejected": {name: why}}``;
    an agent counts as collected when a ready manifest lists files for it and every one is written."""
    got: set[int] = set()
    written, rejected = {}, {}  # written: name -> SHA-256; rejected: name -> why (dropped if a later answer is good)
    start = time.monotonic()
    last_answer = start
    while True:
        manifests, blobs = {}, {}
        for reply in session.get(keys.run_files(run_id, "*"), timeout=10.0):
            if reply.ok is None:
                continue
            _, _, rest = str(reply.ok.key_expr).partition(f"/{run_id}/files/")
            launcher, _, name = rest.partition("/")
            if name == "manifest":
                try:
                    manifests[launcher] = json.loads(reply.ok.payload.to_bytes())
                except ValueError:
                    rejected[f"{launcher}/manifest"] = "unreadable"
            else:
                blobs[(launcher, name)] = reply.ok.payload.to_bytes()
        if manifests:
            last_answer = time.monotonic()
        for launcher, m in manifests.items():
            if not (isinstance(m, dict) and isinstance(m.get("files", {}), dict) and isinstance(m.get("agents", []), list)):
                rejected[f"{launcher}/manifest"] = "malformed"
                continue
            if not m.get("ready"):
                continue
            for name, digest in m.get("files", {}).items():
                match = FILE_NAME.fullmatch(str(name))
                blob = blobs.get((launcher, name))
                where = f"{launcher}/{name}"
                if not match or int(match.group(1)) not in expected:
                    rejected[where] = "not a file of an agent run elsewhere"
                elif written.get(name) == digest:
                    continue  # already written by an earlier round (another joiner was not ready)
                elif blob is None or hashlib.sha256(blob).hexdigest() != digest:
                    rejected[where] = "arrived incomplete (SHA-256 differs)"
                else:
                    tmp = rundir / f".{name}.part"
                    tmp.write_bytes(blob)
                    tmp.replace(rundir / name)
                    written[name] = digest
                    rejected.pop(where, None)
            for i in m.get("agents", []):  # collected: every file the manifest lists for it is written
                names = [n for n in m.get("files", {}) if (g := FILE_NAME.fullmatch(str(n))) and int(g.group(1)) == i]
                if i in expected and names and all(n in written for n in names):
                    got.add(i)
        missing = sorted(expected - got)
        now = time.monotonic()
        if not missing or now - last_answer > NOBODY_S or now - start > COLLECT_TIMEOUT_S:
            return {"agents": sorted(got), "missing": missing, "files": sorted(written), "rejected": rejected}
        say(f"  collecting the files of agents {missing} from the joining launchers")
        time.sleep(0.5)
