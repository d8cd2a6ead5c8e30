"""What every figure function shares: saving and closing."""

import matplotlib.pyplot as plt


def finish(fig, path=None, dpi: int = 150):
    """Save ``fig`` to ``path`` (any format matplotlib writes) and close it, when ``path`` is
    given; return ``fig`` (still open when it was not saved)."""
    if path is not None:
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
    return fig
