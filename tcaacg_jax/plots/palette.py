"""Colours and axis labels shared by the figures (the paper's where it has them)."""

PUSHOFF_COLOUR = "#9b59b6"  # the paper's semi-transparent purple for single support pushoff
DS_COLOUR = "0.85"
PERIOD_COLOURS = {1: "teal", 2: "cyan", 4: "olive", 8: "orange"}  # the paper's S_1, S_2, S_4, S_8
METRIC_LABELS = {"speed": "horizontal speed V [m/s]", "mcot": "mechanical cost of transport mCoT"}
FRONT_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple")
