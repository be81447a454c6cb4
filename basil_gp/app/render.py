"""Animate one episode of a policy: Gymnasium's own frames beside the policy text.

Needs the optional ``render`` extra (Pillow, and pygame for Gymnasium's classic-control
drawing): ``pip install "basil-gp[render]"``. Rendering is headless: SDL's ``dummy``
video driver is used unless ``SDL_VIDEODRIVER`` is already set.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..base.errors import MissingExtraError, TaskError
from ..base.tasks import TaskSpec, check_policy_fits, get_task
from ..language.policy import Policy
from ..language.syntax import format_number, unparse
from .explain import Trace, run_episode

INSTALL_HINT = 'pip install "basil-gp[render]"'

_BACKGROUND = (255, 255, 255)
_TEXT = (34, 34, 34)
_MUTED = (110, 110, 110)
_HIGHLIGHT = (255, 221, 87)
_MARK = (200, 40, 40)


def _require_render_deps():
    """Import Pillow and pygame, or raise :class:`MissingExtraError` naming the extra."""
    missing = []
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        missing.append("Pillow")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame  # noqa: F401  (Gymnasium's classic-control renderer needs it)
    except ImportError:
        missing.append("pygame")
    if missing:
        raise MissingExtraError(
            f"rendering needs {' and '.join(missing)}, which "
            f"{'is' if len(missing) == 1 else 'are'} not installed. "
            f"Install the render extra with: {INSTALL_HINT}"
        )
    return Image, ImageDraw, ImageFont


def _font(image_font, size: int):
    try:
        return image_font.truetype("DejaVuSansMono.ttf", size)
    except OSError:
        try:
            return image_font.load_default(size=size)
        except TypeError:  # Pillow < 10.1
            return image_font.load_default()


class _Panel:
    """Draws the frame with the policy text beside it, the firing rule highlighted."""

    def __init__(self, modules, policy: Policy, spec: TaskSpec, seed: int, height: int):
        self.Image, self.ImageDraw, image_font = modules
        self.font = _font(image_font, 12)
        self.spec, self.seed, self.height = spec, seed, height
        self.lines = unparse(policy, spec, names=True).splitlines()
        probe = self.ImageDraw.Draw(self.Image.new("RGB", (1, 1)))
        box = probe.textbbox((0, 0), "Ag", font=self.font)
        self.line_height = box[3] - box[1] + 6
        widest = max(
            probe.textlength(text, font=self.font)
            for text in [*self.lines, f"{spec.id}  seed {seed}", "step 00000  return -00000.0"]
        )
        self.text_width = int(widest) + 28
        self.palette = None

    def compose(self, frame, step: int, rule: int | None, reward: float, end: str = ""):
        """One RGB image: the scaled frame, then the header and the policy lines."""
        Image = self.Image
        picture = Image.fromarray(frame)
        width = round(picture.width * self.height / picture.height)
        picture = picture.resize((width, self.height), Image.Resampling.LANCZOS)
        text_height = self.line_height * (len(self.lines) + 3) + 16
        canvas = Image.new(
            "RGB", (width + self.text_width, max(self.height, text_height)), _BACKGROUND
        )
        canvas.paste(picture, (0, 0))
        draw = self.ImageDraw.Draw(canvas)
        x, y = width + 14, 8
        draw.text((x, y), f"{self.spec.id}  seed {self.seed}", fill=_MUTED, font=self.font)
        y += self.line_height
        status = f"step {step}  return {format_number(reward)}" + (f"  ({end})" if end else "")
        draw.text((x, y), status, fill=_TEXT, font=self.font)
        y += self.line_height + self.line_height // 2
        firing = len(self.lines) - 1 if rule is None else rule - 1
        for i, text in enumerate(self.lines):
            if i == firing:
                draw.rectangle(
                    (x - 8, y - 3, canvas.width - 4, y + self.line_height - 4), fill=_HIGHLIGHT
                )
                draw.rectangle((x - 8, y - 3, x - 5, y + self.line_height - 4), fill=_MARK)
            draw.text((x, y), text, fill=_TEXT, font=self.font)
            y += self.line_height
        return canvas

    def to_palette(self, image):
        """``image`` on one shared palette (built from the first frame), no dithering."""
        if self.palette is None:
            self.palette = image.quantize(colors=128, method=self.Image.Quantize.MEDIANCUT)
        return image.quantize(palette=self.palette, dither=self.Image.Dither.NONE)


def render_gif(
    policy: Policy,
    task: str | TaskSpec,
    path: str | os.PathLike,
    seed: int = 0,
    steps: int | None = None,
    fps: int = 30,
    *,
    height: int = 200,
) -> Trace:
    """Write an animated GIF of one episode: Gymnasium's frame beside the policy text.

    The episode is the one of :func:`basil_gp.app.explain.trace` (``reset(seed=seed)``), drawn
    by ``gymnasium.make(task, render_mode="rgb_array")``. There is one frame per step plus
    the first; frame ``k`` shows the state after ``k`` steps, the return so far, and
    highlights the rule that fires on that state (``else`` for the fallback).

    Args:
        policy: the policy to run.
        task: a Gymnasium id or :class:`TaskSpec` with an ``rgb_array`` render mode.
        path: where to write the GIF.
        seed: the seed of ``reset``.
        steps: stop after this many steps (``None``: until the episode ends).
        fps: frames per second of the animation.
        height: height in pixels of the environment's frame (it is scaled to it).

    Returns:
        The :class:`~basil_gp.app.explain.Trace` of the episode drawn.

    Raises:
        MissingExtraError: Pillow or pygame is not installed.

    Example:
        >>> import tempfile, pathlib
        >>> from basil_gp.language.syntax import parse
        >>> out = pathlib.Path(tempfile.mkdtemp()) / "episode.gif"
        >>> t = render_gif(parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", out, steps=3)
        >>> len(t.steps), out.exists()
        (3, True)
    """
    modules = _require_render_deps()

    spec = get_task(task)
    check_policy_fits(policy, spec)
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be at least 0 (or None), got {steps}")
    if steps is None:
        spec.time_limit()  # else an episode might never end
    panel = _Panel(modules, policy, spec, int(seed), int(height))
    frames = []
    env = spec.make_env(render_mode="rgb_array")
    # the newest frame waits: the last one is labelled at the end
    pending: list[tuple[np.ndarray, int, int | None, float]] = []

    def grab(k: int, env, rule: int | None, reward: float) -> None:
        if pending:
            frames.append(panel.to_palette(panel.compose(*pending.pop())))
        frame = env.render()
        if not isinstance(frame, np.ndarray) or frame.ndim != 3:
            raise TaskError(f"{spec.id} draws no rgb_array frame; it cannot be rendered")
        pending.append((frame, k, rule, reward))

    try:
        result = run_episode(env, policy, spec, seed=seed, steps=steps, on_state=grab)
    finally:
        env.close()
    end = "terminal" if result.terminated else ("time limit" if result.truncated else "")
    frames.append(panel.to_palette(panel.compose(*pending.pop(), end=end)))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=max(int(round(1000 / fps)), 20),
        loop=0,
        optimize=False,
        disposal=1,
    )
    return result


__all__ = ["INSTALL_HINT", "MissingExtraError", "render_gif"]
