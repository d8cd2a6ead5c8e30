"""Paper Fig. 6 at every impulsive pushoff timing, as the README's tables: k = 300 and k = 100 N/m
against the impulsive pushoff just before the collision (pre), after it with the front foot a
unilateral contact (post) or pinned (post_pinned, Kuo 2002), and with it (simultaneous).

    python examples/pushoff_timing.py --out figs --resolution small [--no-search]

The atlases are those of ``tcaacg figures`` (``paper.figures.model_atlases``: reused from
``--out`` when there, else computed and saved there); the figure is ``--out``/fig6_timings.png.
"""

import argparse
from pathlib import Path

import numpy as np

from tcaacg_jax.analysis.pareto import cheapest_at_speed, stable_gaits
from tcaacg_jax.paper.figures import LABELS, RESOLUTIONS, TIMING_LABELS, compare_timings, model_atlases, plot_timings

SPEEDS = (0.6, 0.8, 0.9, 1.0, 1.05, 1.2)


def _span(x, unit="", digits=3):
    return "-" if x is None else f"{x[0]:.{digits}f}–{x[1]:.{digits}f}{unit}"


def _versus(s):
    if s is None:
        return "-", "-", "-"
    cheaper = f"{100 * s['cheaper_fraction']:.0f} % of {_span(s['speeds'], ' m/s', 2)}"
    if s["cheaper_speeds"]:
        cheaper += " (at " + ", ".join(_span(r, " m/s", 2) for r in s["cheaper_speeds"]) + ")"
    faster = f"{100 * s['faster_fraction']:.0f} % of {_span(s['costs'], '', 4)}"
    if s["faster_costs"]:
        faster += " (at " + ", ".join(_span(r, "", 4) for r in s["faster_costs"]) + ")"
    return cheaper, faster, s["claim"]


def main(out, resolution, workers, search):
    ds, no_gait = model_atlases(out, resolution, workers=workers, search=search)
    rows = compare_timings(ds, no_gait)
    gaits = {name: stable_gaits(d) for name, d in ds.items()}
    plot_timings(gaits, rows, path=Path(out) / "fig6_timings.png")
    print(f"resolution {resolution}{'' if search else ', continuation only'}; figure {Path(out) / 'fig6_timings.png'}")
    print()
    print(
        "| timing | stable gaits | their speeds | max abs(impact loss − E)/E | k = 300 cheaper over | k = 300 faster over | claim at k = 300 | claim at k = 100 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for row in rows.values():
        if row["no_gait"]:
            print(f"| {row['timing']} | 0 ({row['no_gait']}) | - | - | - | - | - | - |")
            continue
        cheaper, faster, claim = _versus(row["k300"])
        claim100 = _versus(row["k100"])[2]
        balance = "-" if row["balance"] is None else f"{row['balance']:.1e}"
        print(
            f"| {row['timing']} | {row['stable_gaits']} | {_span(row['speed'], ' m/s', 2)} | {balance} "
            f"| {cheaper} | {faster} | {claim} | {claim100} |"
        )
    print()
    shown = ["k100", "k300"] + [n for n in rows if n in gaits and len(gaits[n]["speed"])]
    print(
        "| least speed [m/s] | " + " | ".join(f"cheapest mCoT, {TIMING_LABELS.get(n, LABELS[n])}" for n in shown) + " |"
    )
    print("|---" * (len(shown) + 1) + "|")
    for v in SPEEDS:
        cells = [cheapest_at_speed(gaits[n]["speed"], gaits[n]["mcot"], v)[0] for n in shown]
        print(f"| {v:g} | " + " | ".join("-" if np.isnan(c) else f"{c:.4f}" for c in cells) + " |")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="figs", help="folder for the atlases and the figure (default figs)")
    parser.add_argument("--resolution", choices=sorted(RESOLUTIONS), default="small")
    parser.add_argument("--workers", type=int, default=1, help="processes per atlas (default 1)")
    parser.add_argument(
        "--no-search", action="store_true", help="atlases by continuation only, no find_gait where it fails (faster)"
    )
    args = parser.parse_args()
    main(args.out, args.resolution, args.workers, not args.no_search)
