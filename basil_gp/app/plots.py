"""Pictures of a run: the archive heatmap and the progress curve.

Each function returns a matplotlib ``Figure`` (shown inline by Jupyter) and writes it
to ``path`` when one is given. No pyplot and no backend change: the figures work the
same in scripts, servers and notebooks.

Example:
    >>> from basil_gp import algorithms, make_toolbox, plots
    >>> tb = make_toolbox("CartPole-v1", seed=0)
    >>> archive, logbook = algorithms.basil(tb.population(n=10), tb, ngen=2,
    ...                                     cxpb=0.5, mutpb=0.5, n_elites=3, verbose=False)
    >>> type(plots.archive_heatmap(archive)).__name__, type(plots.progress(logbook)).__name__
    ('Figure', 'Figure')
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..search.archive import MapElites


def _figure(size: tuple[float, float]):
    from matplotlib.figure import Figure

    return Figure(figsize=size, dpi=110)


def _finish(fig, path: str | Path | None):
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def archive_heatmap(archive: MapElites, path: str | Path | None = None, title: str = "archive"):
    """Cells by descriptor, coloured by fitness (the first two axes of the grid).

    Example:
        >>> import tempfile, pathlib
        >>> from basil_gp import make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> population = tb.population(n=10)
        >>> _ = tb.evaluate_population(population, 1)
        >>> archive = tb.archive()
        >>> _ = archive.update(population)
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "archive.png"
        >>> fig = archive_heatmap(archive, path, title="CartPole-v1")
        >>> fig.axes[0].get_title() == f"CartPole-v1: {len(archive)} elites"
        True
        >>> path.read_bytes()[:4]
        b'\\x89PNG'
    """
    bins = archive.bins + (1,) * max(0, 2 - len(archive.bins))
    grid = np.full(bins[:2], np.nan)
    for cell, elite in archive.items():
        index = tuple(cell[:2]) + (0,) * max(0, 2 - len(cell))
        value = elite.fitness.values[0]
        grid[index] = value if np.isnan(grid[index]) else max(grid[index], value)
    ranges = archive.ranges + ((0.0, 1.0),) * max(0, 2 - len(archive.ranges))
    labels = archive.labels + ("",) * max(0, 2 - len(archive.labels))
    fig = _figure((6, 4.2))
    ax = fig.subplots()
    (x0, x1), (y0, y1) = ranges[0], ranges[1]
    image = ax.imshow(
        grid.T, origin="lower", aspect="auto", extent=(x0, x1, y0, y1), cmap="viridis"
    )
    fig.colorbar(image, ax=ax, label="fitness")
    ax.set_xlabel(labels[0])
    if labels[0] == "rules":  # the structure descriptor: whole rule counts
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(labels[1])
    ax.set_title(f"{title}: {len(archive)} elites")
    return _finish(fig, path)


def progress(logbook, path: str | Path | None = None, title: str = "progress"):
    """Best fitness, best return and validation mean per generation.

    Example:
        >>> import tempfile, pathlib
        >>> from basil_gp import algorithms, make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> _, logbook = algorithms.basil(tb.population(n=10), tb, ngen=2,
        ...                               cxpb=0.5, mutpb=0.5, n_elites=3, verbose=False)
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "progress.png"
        >>> fig = progress(logbook, path)
        >>> len(fig.axes[0].lines), path.stat().st_size > 0
        (4, True)
    """
    gens = [r["gen"] for r in logbook]
    fig = _figure((6, 4))
    ax = fig.subplots()
    ax.plot(gens, [r["best"] for r in logbook], label="best fitness")
    ax.plot(gens, [r["return"] for r in logbook], label="best mean return (search)")
    ax.plot(gens, [r["val"] for r in logbook], label="validation mean", linestyle="--")
    if logbook and "mean" in logbook[0]:
        ax.plot(gens, [r["mean"] for r in logbook], label="archive mean fitness")
    ax.set_xlabel("generation")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.legend()
    return _finish(fig, path)
