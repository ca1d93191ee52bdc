"""Headless screenshots of an .rrd with the rerun-sdk wheel's own viewer (Mesa's software Vulkan).

The viewer runs as ``rerun --headless`` bound to 127.0.0.1 and is driven by
``rerun.experimental.ViewerClient``: open the file, wait until nothing is loading, set the time,
take one PNG per view. ``--screenshot-to`` is not used: it shoots before the file has loaded.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

RERUN = Path(sys.executable).with_name("rerun")


class NoVulkan(RuntimeError):
    """The headless viewer could not render here (no Vulkan adapter)."""


@contextmanager
def headless_viewer(size: str = "1600x1000"):
    """A ViewerClient connected to a headless viewer of its own (its process group stopped at the end)."""
    from rerun.experimental import ViewerClient

    from zennet.session import free_port

    port = free_port()
    env = {**os.environ, "WGPU_BACKEND": os.environ.get("WGPU_BACKEND", "vulkan")}
    env.setdefault("XDG_RUNTIME_DIR", tempfile.mkdtemp(prefix="xdg-rerun-"))
    log = tempfile.NamedTemporaryFile("w+", suffix=".log", delete=False)
    proc = subprocess.Popen([str(RERUN), "--headless", "--bind", "127.0.0.1", "--port", str(port), "--window-size",
                             size, "--hide-welcome-screen", "--threads", "1"], stdout=log, stderr=subprocess.STDOUT,
                            env=env, start_new_session=True)
    try:
        client = None
        for _ in range(120):
            if proc.poll() is not None:
                raise NoVulkan(f"the headless viewer exited with {proc.returncode}: {Path(log.name).read_text()[-500:]}")
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                client.get_state()
                break
            except Exception:  # noqa: BLE001 - not up yet
                client = None
                time.sleep(0.5)
        if client is None:
            raise NoVulkan(f"no headless viewer on port {port}: {Path(log.name).read_text()[-500:]}")
        yield client
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def shoot(client, rrd: Path, times: list[float], settle: float = 1.5) -> dict[str, dict[float, np.ndarray]]:
    """{view name: {time: RGB image}} for every visible view of the file, paused at each time."""
    from PIL import Image

    client.close("all")
    client.open(str(Path(rrd).resolve()))
    t_start = time.monotonic()
    while True:
        state = client.get_state()
        if (not state.loading and state.recordings and all(r.timelines for r in state.recordings)) \
                or time.monotonic() - t_start > 60:
            break
        time.sleep(0.5)
    out: dict[str, dict[float, np.ndarray]] = {}
    for t in times:
        client.set_time("sim_time", duration=t, play_state="paused")
        time.sleep(settle)
        for view in client.get_state().views:
            if view.visible:
                try:
                    png = client.take_screenshot(view.view_id)
                except Exception as exc:  # noqa: BLE001 - no adapter: the render fails here
                    raise NoVulkan(f"take_screenshot failed: {exc}") from exc
                out.setdefault(view.name, {})[t] = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    return out


def color_mask(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> np.ndarray:
    """Pixels within ``tol`` of the colour in every channel."""
    return np.all(np.abs(img.astype(int) - np.array(rgb)) <= tol, axis=2)
