"""Pictures of a run: the archive heatmap and the progress curve (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .archive import MapElites


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def archive_heatmap(archive: MapElites, path: str | Path, title: str = "archive") -> None:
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
        >>> archive_heatmap(archive, path, title="CartPole-v1")
        >>> path.read_bytes()[:4]
        b'\\x89PNG'
    """
    plt = _pyplot()
    bins = archive.bins + (1,) * max(0, 2 - len(archive.bins))
    grid = np.full(bins[:2], np.nan)
    for cell, elite in archive.items():
        index = tuple(cell[:2]) + (0,) * max(0, 2 - len(cell))
        value = elite.fitness.values[0]
        grid[index] = value if np.isnan(grid[index]) else max(grid[index], value)
    ranges = archive.ranges + ((0.0, 1.0),) * max(0, 2 - len(archive.ranges))
    labels = archive.labels + ("",) * max(0, 2 - len(archive.labels))
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
    (x0, x1), (y0, y1) = ranges[0], ranges[1]
    image = ax.imshow(
        grid.T, origin="lower", aspect="auto", extent=(x0, x1, y0, y1), cmap="viridis"
    )
    fig.colorbar(image, ax=ax, label="fitness")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(f"{title}: {len(archive)} elites")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def progress(logbook, path: str | Path, title: str = "progress") -> None:
    """Best fitness, best return and validation mean per generation.

    Example:
        >>> import tempfile, pathlib
        >>> from basil_gp import algorithms, make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> _, logbook = algorithms.basil(tb.population(n=10), tb, tb.archive(), ngen=2,
        ...                               cxpb=0.5, mutpb=0.5, n_elites=3, verbose=False)
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "progress.png"
        >>> progress(logbook, path)
        >>> path.stat().st_size > 0
        True
    """
    plt = _pyplot()
    gens = [r["gen"] for r in logbook]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    ax.plot(gens, [r["best"] for r in logbook], label="best fitness")
    ax.plot(gens, [r["return"] for r in logbook], label="best mean return (search)")
    ax.plot(gens, [r["val"] for r in logbook], label="validation mean", linestyle="--")
    if logbook and "mean" in logbook[0]:
        ax.plot(gens, [r["mean"] for r in logbook], label="archive mean fitness")
    ax.set_xlabel("generation")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
