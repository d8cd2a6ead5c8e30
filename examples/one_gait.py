"""Find the TC-AACG gait at the paper's p2 (k = 100 N/m, r0 = 0.11 m, trig = -0.25 rad) through
the Python API, check its energy balance, and plot one stride (paper Fig. 3 inset).

    python examples/one_gait.py [--out stride_p2.png]
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import tcaacg_jax as tc
from tcaacg_jax.plots.stride import plot_stride


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="stride_p2.png")
    args = ap.parse_args()

    params = tc.Params(k=100.0, r0=0.11, trig=-0.25)
    gait = tc.find_gait(params)  # walk, else coarse search + Newton
    print(
        f"{gait.status}: period {gait.period}, q* = {np.round(gait.fixed_point, 8)}, "
        f"max|eig| = {gait.max_abs_eig:.4f}, speed {gait.speed:.4f} m/s, mCoT {gait.mcot:.4f}"
    )

    q = jnp.asarray(gait.fixed_point)
    q_next, info = tc.poincare_map(q, params)
    print(
        f"|G(q*) - q*| = {float(jnp.max(jnp.abs(q_next - q))):.2e}; "
        f"energy in {float(info.energy_in):.6f} J, impact loss {float(info.impact_loss):.6f} J, "
        f"pushoff class {tc.PUSHOFF_CLASS_NAMES[int(info.pushoff_class)]}"
    )

    jacobian = jax.jacfwd(lambda q: tc.poincare_map(q, params)[0])(q)
    print("eigenvalues of DG:", np.round(np.linalg.eigvals(np.asarray(jacobian)), 6))

    # Speed at p2 for a range of trigger angles, in one vmapped batch.
    trig = np.linspace(-0.35, -0.15, 5)
    batch = tc.Params(k=np.full(5, 100.0), r0=0.11, trig=trig)
    _, infos = tc.map_batch(jnp.tile(q, (5, 1)), batch)
    for t, s, v in zip(trig, infos.status, infos.speed):
        print(f"  trig {t:+.2f}: first step from q*: {tc.status_name(s):8s} speed {float(v):.4f} m/s")

    plot_stride(tc.stride(q, params), title="p2: k=100 N/m, r0=0.11 m, trig=-0.25 rad", path=args.out)
    print(f"stride plot: {args.out}")


if __name__ == "__main__":
    main()
