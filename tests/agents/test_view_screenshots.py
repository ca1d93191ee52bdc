"""The Rerun view as a user sees it: headless screenshots of a live run's run.rrd, judged by pixels.

Needs Mesa's software Vulkan (Debian mesa-vulkan-drivers, libvulkan1; .ci/run installs them): it
skips with the reason elsewhere, and fails instead where ZENNET_REQUIRE_VULKAN=1 (CI) says it must run.
"""

import os

import numpy as np
import pytest

from agents.view_layout import palette
from tests.agents.rerun_shots import NoVulkan, color_mask, headless_viewer, shoot


def _shots(paths_and_times):
    try:
        with headless_viewer() as client:
            return [shoot(client, path, times) for path, times in paths_and_times]
    except NoVulkan as exc:
        if os.environ.get("ZENNET_REQUIRE_VULKAN") == "1":
            raise
        pytest.skip(f"no headless Rerun viewer here (apt-get install mesa-vulkan-drivers libvulkan1): {exc}")


def _view(shots, prefix):
    return next(v for k, v in shots.items() if k.startswith(prefix))


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_the_live_view_shows_the_rendezvous_the_convergence_and_the_verdict(ring_run, tmp_path):
    from agents.cli import main
    from tests.agents.conftest import CONFIG

    run, _ = ring_run
    sim = tmp_path / "sim"
    assert main(["simulate", str(CONFIG), "-o", str(sim), "--duration", "7", "--rerun", "save", "--no-figures",
                 "-q"]) == 0
    live, simulated = _shots([(run / "run.rrd", [1.0, 7.0]), (sim / "run.rrd", [7.0])])
    colors = palette(5)
    boxes = {}
    for t, img in _view(live, "positions").items():
        mask = np.zeros(img.shape[:2], bool)
        for c in colors:
            mask |= color_mask(img, c, 30)
        ys, xs = np.nonzero(mask)
        assert len(xs) > 20, f"no agent drawn at t = {t} s"
        boxes[t] = (xs.max() - xs.min()) * (ys.max() - ys.min())
    # the view no longer re-fits: the agents' colours cover a much smaller area at the end (rendezvous)
    assert boxes[7.0] < boxes[1.0] / 10, boxes
    # one colour per agent: all five are on screen at 1 s
    img = _view(live, "positions")[1.0]
    assert all(color_mask(img, c, 30).sum() >= 5 for c in colors)
    conv = _view(live, "convergence")[7.0]
    for c in colors:  # each agent's log10 distance falls from left to right
        ys, xs = np.nonzero(color_mask(conv, c, 30))
        w = conv.shape[1]
        assert ys[xs < 0.3 * w].mean() < ys[xs > 0.7 * w].mean() - 30, c
    # the design panel holds the verification of the live run; the simulation has none
    def lower_text(img):
        return int((img[img.shape[0] // 2:].mean(axis=2) > 150).sum())
    assert lower_text(_view(live, "design")[7.0]) > 3 * max(1, lower_text(_view(simulated, "design")[7.0]))
