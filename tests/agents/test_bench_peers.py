"""``zennet bench peers``: every short-lived peer was heard and killed, and the growth per peer is
the least-squares slope of the readings it reports."""

import math

from scipy.stats import linregress

from agents.bench_peers import bench_peers


def test_short_lived_peers_are_heard_killed_and_measured():
    lines = []
    result = bench_peers(False, lines.append, peers=4, batch=1)
    assert result["every_peer_heard"] and result["killed"], result
    assert result["samples_per_peer"]["min"] >= 50  # 100 a second for 1.5 s, less start-up
    assert [k for k, _ in result["rss_anon_kib"]] == [0, 1, 2, 3, 4]
    pts = [(k, v) for k, v in result["rss_anon_kib"] if k >= 1]
    assert math.isclose(result["growth_kib_per_peer"], linregress(*zip(*pts)).slope, rel_tol=1e-9, abs_tol=1e-9)
    assert any("KiB of RssAnon per peer" in line for line in lines)
