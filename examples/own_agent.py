"""Your own agent from A and B: a damped planar mass on a path of four, chapter 3 and chapter 4.

    python examples/own_agent.py
"""

import numpy as np

from designer import delay_lqr, distributed_lqr, graphs


def main() -> None:
    # a unicycle-like point mass with drag 0.5: x' = v, v' = -0.5 v + u (one axis)
    A = [[0.0, 1.0], [0.0, -0.5]]
    B = [[0.0], [1.0]]
    L = graphs.laplacian("path", 4)
    ch3 = distributed_lqr(A, B, L, Q1=[[4.0, 0.0], [0.0, 1.0]], Q2=2.0, R=1.0)
    print(f"chapter 3: K = {ch3.K.round(4).tolist()}, Phi = {ch3.Phi.round(4).tolist()}, "
          f"exact delay margin {ch3.exact.tau:.4f} s")
    H = np.array([[1.0, 1.0]])  # the coupling gain on z_i, fixed
    ch4 = delay_lqr(A, B, L, Q=1.0, R=1.0, H=H, method="delay_dependent_varying", tau_max=0.2)
    print(f"chapter 4 (Theorem 4.3.3, every delay up to 0.2 s): K = {ch4.K.round(4).tolist()}, "
          f"exact margin {ch4.exact.tau:.4f} s")


if __name__ == "__main__":
    main()
