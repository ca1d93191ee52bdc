"""``zennet bench peers``: for each kind of short-lived peer, every peer was heard and killed,
and the growth per peer is the least-squares slope of the readings it reports."""

import math

from scipy.stats import linregress

from agents.bench.peers import KINDS, bench_peers


def test_short_lived_peers_of_each_kind_are_heard_killed_and_measured():
    lines = []
    result = bench_peers(False, lines.append, peers=3, batch=1)
    assert result["every_peer_heard"] and result["killed"], result
    assert set(result["kinds"]) == set(KINDS)
    for kind, r in result["kinds"].items():
        assert r["every_peer_heard"] and r["killed"], (kind, r)
        assert r["samples_per_peer"]["min"] >= 50  # 100 a second for 1.5 s, less start-up
        assert [k for k, _ in r["rss_anon_kib"]] == [0, 1, 2, 3]
        assert all(v > 1000 for _, v in r["rss_anon_kib"])  # a live host's RssAnon, in KiB
        pts = [(k, v) for k, v in r["rss_anon_kib"] if k >= 1]
        assert math.isclose(r["growth_kib_per_peer"], linregress(*zip(*pts)).slope, rel_tol=1e-9, abs_tol=1e-9)
        late = [(k, v) for k, v in pts if k >= 1.5]
        assert math.isclose(r["growth_kib_per_peer_second_half"], linregress(*zip(*late)).slope,
                            rel_tol=1e-9, abs_tol=1e-9)
        assert any(line.startswith(f"{kind}: after the first 1 peers") for line in lines)
