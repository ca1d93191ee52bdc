"""Design the thesis example of section 3.6 in a few lines, and simulate it.

    python examples/design_thesis_ring.py
"""

import numpy as np

from designer import distributed_lqr, graphs, models, network_delay_bounds, simulate


def main() -> None:
    A, B = models.double_integrator_2d()  # x' = A x + B u, state [x, y, vx, vy]
    L = graphs.laplacian("ring", 5)
    design = distributed_lqr(A, B, L, Q1=10.0, Q2=25.0, R=1.0)
    print(f"Phi = {np.diag(design.Phi).round(4)}, cost bound {design.cost_bound:.2f}")
    bounds = network_delay_bounds(design, ("implicit", "discretized", "exact"), n_parts=(1,))
    print(f"certified delay (Prop 5): {bounds.bounds['discretized_np1'].tau:.4f} s, "
          f"exact margin {bounds.exact.tau:.4f} s")
    x0 = np.zeros((5, 4))
    x0[:, :2] = np.random.default_rng(1).uniform(-5, 5, (5, 2))
    traj = simulate(design, x0, 10.0, tau=0.14)
    print(f"spread after 10 s at tau = 0.14 s: {np.abs(traj.x[-1, :, :2]).max():.4f}")


if __name__ == "__main__":
    main()
