"""Pictures of a run: the archive heatmap and the progress curve.

Each function draws into the matplotlib ``Axes`` given as ``ax`` and returns it, or
makes a ``Figure``, returns it (Jupyter shows it inline) and writes it to ``path`` when
one is given. No pyplot and no backend change: the figures work the same in scripts,
servers and notebooks.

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
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..search.archive import MapElites

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap
    from matplotlib.figure import Figure


def _figure(size: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=size, dpi=110)


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def _target(
    ax: Axes | None, path: str | Path | None, size: tuple[float, float]
) -> tuple[Axes, Figure | None]:
    """``ax``, or the axes of a new figure and that figure; refuses a path in ``ax``'s place."""
    if isinstance(ax, (str, Path)):
        raise TypeError(f"ax is the Axes to draw in, got {ax!r}: write to a file with path=...")
    if ax is None:
        figure = _figure(size)
        return figure.subplots(), figure
    if path is not None:
        raise ValueError("path= saves a figure this function makes; with ax=, save your own")
    return ax, None


def archive_heatmap(
    archive: MapElites,
    ax: Axes | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = "archive",
    cmap: str | Colormap = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    cbar: Literal["auto"] | Axes | None = "auto",
) -> Figure | Axes:
    """Cells by descriptor, coloured by fitness (the first two axes of the grid).

    As pyribs' ``grid_archive_heatmap``, it draws into ``ax`` when one is given, and
    with ``cbar`` ``"auto"`` (a colour bar beside it), ``None`` or the Axes of the bar.
    A grid of more than two axes shows, in each cell, the best elite over the others.

    Args:
        archive: the archive to draw.
        ax: the Axes to draw in; by default a new figure.
        path: where to save the new figure (only without ``ax``).
        title: the title, followed by the number of elites; ``None`` for none.
        cmap: the colour map of the fitness.
        vmin: the fitness at the low end of the colours (default: the lowest).
        vmax: the fitness at the high end of the colours (default: the highest).
        cbar: ``"auto"``, ``None`` or the Axes to draw the colour bar in.

    Returns:
        The new ``Figure`` without ``ax`` (Jupyter shows it); ``ax`` itself otherwise.

    Example:
        >>> import tempfile, pathlib
        >>> from matplotlib.figure import Figure
        >>> from basil_gp import make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> population = tb.population(n=10)
        >>> _ = tb.evaluate_population(population, 1)
        >>> archive = tb.archive()
        >>> _ = archive.update(population)
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "archive.png"
        >>> fig = archive_heatmap(archive, path=path, title="CartPole-v1")
        >>> fig.axes[0].get_title() == f"CartPole-v1: {len(archive)} elites"
        True
        >>> path.read_bytes()[:4]
        b'\\x89PNG'
        >>> left, right = Figure().subplots(1, 2)
        >>> archive_heatmap(archive, left, cbar=None) is left, len(left.images)
        (True, 1)
    """
    target, figure = _target(ax, path, (6, 4.2))
    dims = archive.dims + (1,) * max(0, 2 - len(archive.dims))
    grid = np.full(dims[:2], np.nan)
    for cell, elite in archive.items():
        index = tuple(cell[:2]) + (0,) * max(0, 2 - len(cell))
        value = elite.fitness.values[0]
        grid[index] = value if np.isnan(grid[index]) else max(grid[index], value)
    ranges = archive.ranges + ((0.0, 1.0),) * max(0, 2 - len(archive.ranges))
    labels = archive.labels + ("",) * max(0, 2 - len(archive.labels))
    (x0, x1), (y0, y1) = ranges[0], ranges[1]
    image = target.imshow(
        grid.T,
        origin="lower",
        aspect="auto",
        extent=(x0, x1, y0, y1),
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
    )
    if cbar == "auto":
        target.figure.colorbar(image, ax=target, label="fitness")
    elif cbar is not None:
        target.figure.colorbar(image, cax=cbar, label="fitness")
    target.set_xlabel(labels[0])
    if labels[0] == "rules":  # the structure descriptor: whole rule counts
        from matplotlib.ticker import MaxNLocator

        target.xaxis.set_major_locator(MaxNLocator(integer=True))
    target.set_ylabel(labels[1])
    if title is not None:
        target.set_title(f"{title}: {len(archive)} elites")
    return target if figure is None else _finish(figure, path)


def progress(
    logbook,
    ax: Axes | None = None,
    *,
    path: str | Path | None = None,
    title: str | None = "progress",
) -> Figure | Axes:
    """Best fitness, best return and validation mean per generation.

    Args:
        logbook: the logbook of :func:`basil_gp.algorithms.basil`.
        ax: the Axes to draw in; by default a new figure.
        path: where to save the new figure (only without ``ax``).
        title: the title; ``None`` for none.

    Returns:
        The new ``Figure`` without ``ax``; ``ax`` itself otherwise.

    Example:
        >>> import tempfile, pathlib
        >>> from basil_gp import algorithms, make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> _, logbook = algorithms.basil(tb.population(n=10), tb, ngen=2,
        ...                               cxpb=0.5, mutpb=0.5, n_elites=3, verbose=False)
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "progress.png"
        >>> fig = progress(logbook, path=path)
        >>> len(fig.axes[0].lines), path.stat().st_size > 0
        (4, True)
    """
    target, figure = _target(ax, path, (6, 4))
    gens = [r["gen"] for r in logbook]
    target.plot(gens, [r["best"] for r in logbook], label="best fitness")
    target.plot(gens, [r["return"] for r in logbook], label="best mean return (search)")
    target.plot(gens, [r["val"] for r in logbook], label="validation mean", linestyle="--")
    if logbook and "mean" in logbook[0]:
        target.plot(gens, [r["mean"] for r in logbook], label="archive mean fitness")
    target.set_xlabel("generation")
    target.set_ylabel("return")
    if title is not None:
        target.set_title(title)
    target.legend()
    return target if figure is None else _finish(figure, path)
