"""Colours and axis labels shared by the figures (the paper's where it has them)."""

PUSHOFF_COLOUR = "#9b59b6"  # the paper's semi-transparent purple for single support pushoff
DS_COLOUR = "0.85"
PERIOD_COLOURS = {1: "teal", 2: "cyan", 4: "olive", 8: "orange"}  # the paper's S_1, S_2, S_4, S_8
METRIC_LABELS = {"speed": "horizontal speed V [m/s]", "mcot": "mechanical cost of transport mCoT"}
FRONT_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple")
# The swept parameters in the paper's symbols, with units (axis labels).
AXIS_LABELS = {
    "r0": r"$r_0$ [m]",
    "trig": r"$\theta_{trig}$ [rad]",
    "k": r"$k$ [N/m]",
    "slope": r"$\gamma$ [rad]",
    "energy": r"$E$ [J]",
    "m_b": r"$m_b$ [kg]",
    "l": r"$l$ [m]",
    "b": r"$b$ [m]",
    "g": r"$g$ [m/s$^2$]",
}


def axis_symbol(name: str) -> str:
    """The paper's symbol of a swept parameter, without its unit (``$r_0$`` for ``r0``)."""
    return AXIS_LABELS.get(name, name).split(" [")[0]
