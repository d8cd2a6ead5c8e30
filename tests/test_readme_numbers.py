"""The numbers the README's Results quote from the paper-resolution run are the ones that run
wrote: ``docs/numbers_paper.json`` is the ``numbers.json`` of ``tcaacg figures --resolution
paper`` (the command under "Basins of attraction"), and each claim below is looked up in the
README at the precision the README prints it. Editing a number in one place and not the other
fails here; so does a re-run whose numbers.json changes a quoted figure."""

import json
from pathlib import Path

import pytest

from tcaacg_jax.analysis.atlas import breakdown_line
from tcaacg_jax.paper.figures import FIG6_SPEEDS, PAPER_MODELS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
NUMBERS = json.loads((ROOT / "docs" / "numbers_paper.json").read_text())


def signed(x: float, digits: int) -> str:
    """``x`` as the README prints it, with a typographic minus."""
    return f"{x:.{digits}f}".replace("-", "−")


def percent(x: float) -> str:
    return f"{100 * x:+.0f} %".replace("-", "−")


def quoted(text: str):
    assert text in README, f"README does not quote {text!r} (from docs/numbers_paper.json)"


def test_the_run_is_the_paper_resolution():
    assert NUMBERS["resolution"] == "paper"
    assert NUMBERS["grids"]["k100"] == {"r0": [0.0, 0.16, 161], "trig": [-0.6, 0.3, 91]}


def test_the_paper_numbers_table():
    n = NUMBERS["paper_numbers_k100"]
    quoted(f"| r0 above which the spring extends in single support | 0.078 m | {n['extension_r0']:.3f} m |")
    quoted(f"| largest stable r0 at θ_trig = −0.19 | 0.1435 m | {n['max_stable_r0_at_trig_-0.19']:.3f} m |")
    low, high = n["speed_range_p_ssp"]
    quoted(f"| 0.8–1.2 m/s | {low:.2f}–{high:.2f} m/s |")


def test_the_sample_gaits_and_their_ratios():
    points = {**NUMBERS["points"], "p*": NUMBERS["p_star"]}
    for name, p in points.items():
        quoted(f"| {p['r0']:.3f} | {signed(p['trig'], 2)} | {p['speed']:.3f} | {p['mcot']:.4f} |")
    p1, p2, p3 = (points[n] for n in ("p1", "p2", "p3"))
    quoted(f"| p2 vs p1, mCoT | ≈ −35 % | {percent(p2['mcot'] / p1['mcot'] - 1)} |")
    quoted(f"| p2 vs p1, speed | ≈ −10 % | {percent(p2['speed'] / p1['speed'] - 1)} |")
    quoted(f"| p2 vs p3, speed | ≈ +32 % | {percent(p2['speed'] / p3['speed'] - 1)} |")


def test_k300_against_the_impulsive_pushoff():
    versus = NUMBERS["k300_vs_impulsive"]
    low, high = versus["speeds"]
    assert versus["cheaper_fraction"] == versus["faster_fraction"] == 0.0  # "0 % of either range"
    quoted(f"k = 300 at every speed both reach ({low:.2f}–{high:.2f} m/s) and faster at every cost (0 % of either")


@pytest.mark.parametrize("name", ["k100", "k300", "impulsive"])
def test_what_each_atlas_holds_by_period_and_failure(name):
    quoted(f"`{breakdown_line(NUMBERS['breakdown'][name])}`")


def test_the_fig6_table_of_the_cheapest_gait_at_each_least_speed():
    table = NUMBERS["cheapest_mcot_at_speed"]
    for v in FIG6_SPEEDS:
        row = table[f"{v:g}"]
        quoted("| " + " | ".join([f"{v:g}"] + [f"{row[n]:.4f}" for n in PAPER_MODELS]) + " |")


def test_k300_against_k100():
    versus = NUMBERS["k300_vs_k100"]
    cheaper, faster = (f"{100 * versus[k]:.0f} %" for k in ("cheaper_fraction", "faster_fraction"))
    quoted(f"cheaper over {cheaper} of the common speed range, faster over {faster} of the common cost range")
    low, high = versus["speeds"]
    quoted(f"the common speeds are {low:.2f}–{high:.2f} m/s, and k = 100 is cheaper only at some below")
    last_k100_cheaper = versus["cheaper_speeds"][-1][0]  # k = 300 is cheaper from there to the top
    quoted(f"below {last_k100_cheaper:.2f} m/s")


def test_the_impulsive_pushoff_top_speed_and_energy_balance():
    pre = NUMBERS["fronts_by_timing"]["impulsive"]
    quoted(f"and it reaches {pre['speed'][1]:.2f} m/s")
    quoted(f"balance E against the impact loss to {pre['balance']:.1e} relative".replace("e-0", "e-"))


def test_the_basin_lengths():
    basins = NUMBERS["basins"]
    for which in ("median", "largest"):
        quoted(f"{which} " + ", ".join(f"{x:.2f}" for x in basins[which]))
    for name in ("p2", "p*"):
        quoted(f"| {', '.join(f'{x:.2f}' for x in basins['at'][name])} |")
    ratios = [a / b for a, b in zip(basins["at"]["p*"], basins["at"]["p2"])]
    points = {**NUMBERS["points"], "p*": NUMBERS["p_star"]}
    speed, mcot = (points["p*"][k] / points["p2"][k] - 1 for k in ("speed", "mcot"))
    quoted(
        f"its basin is {min(ratios):.1f}–{max(ratios):.1f}× p2's along every coordinate for "
        f"{-100 * speed:.0f} % less speed and\n{100 * mcot:.0f} % more mCoT"
    )


def timing_row(name: str) -> str:
    """The README's row for one impulsive timing in the paper-resolution table of issue 15."""
    t = NUMBERS["fronts_by_timing"][name]
    versus = t["k300"]
    runs = ", ".join(f"{a:.2f}–{b:.2f}" for a, b in versus["cheaper_speeds"])
    cheaper = f"{100 * versus['cheaper_fraction']:.0f} %" + (f" ({runs} m/s)" if runs else "")
    low, high = t["speed"]
    return (
        f"| {t['timing']} | {t['stable_gaits']} | {low:.2f}–{high:.2f} m/s | {cheaper} | "
        f"{100 * versus['faster_fraction']:.0f} % | {versus['claim']} | {t['k100']['claim']} |"
    )


@pytest.mark.parametrize("name", ["impulsive", "impulsive_post_pinned", "impulsive_simultaneous"])
def test_the_paper_resolution_table_of_pushoff_timings(name):
    quoted(timing_row(name))
