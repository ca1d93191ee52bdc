"""Analyse a general delay system x' = A0 x + A1 x(t - tau): exact margin, certified bounds, roots.

    python examples/delay_system.py
"""

from designer import delay_bound, delay_margin, spectral_abscissa


def main() -> None:
    # the example of Gu, Kharitonov & Chen (2003): analytic delay limit 6.17258
    A0 = [[-2.0, 0.0], [0.0, -0.9]]
    A1 = [[-1.0, 0.0], [-1.0, -1.0]]
    m = delay_margin(A0, A1)
    print(f"exact delay margin {m.tau:.5f} s ({m.kind} at omega = {m.omega:.4f} rad/s)")
    for method, parts in (("implicit", 1), ("discretized", 1), ("discretized", 2), ("descriptor", 1)):
        b = delay_bound(A0, A1, method, n_parts=parts)
        print(f"  {method:12s} n_p = {parts}: certified up to {b.tau:.4f} s ({len(b.steps)} bisection steps)")
    for tau in (1.0, 6.0, 6.5):
        print(f"  spectral abscissa at tau = {tau:g} s: {spectral_abscissa(A0, A1, tau):+.5f}")


if __name__ == "__main__":
    main()
