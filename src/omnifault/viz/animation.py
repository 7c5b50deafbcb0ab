"""Animation of one closed-loop run: robot body and wheels, path so far, NMPC horizon.

The figure is built once; each frame moves the same artists and blits them onto a cached
background with Agg, so a frame costs a few milliseconds. Frames are written as a GIF (Pillow,
one fixed palette for all frames) and, when ``imageio-ffmpeg`` is importable, as an H.264 MP4.
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray
from PIL import Image

from omnifault.viz._common import (
    DETECT_COLOR,
    EXTRA_COLORS,
    FAULT_COLOR,
    HEALTHY_COLOR,
    WHEEL_COLORS,
    check_result,
    detection_event,
    fault_events,
    mode_color,
    mode_label,
    mode_runs,
    predicted_horizon,
    reference_path,
    style_context,
    wheel_colors,
)
from omnifault.viz._movers import FORECAST_COLOR, MOVER_COLOR, MoverArtists, mover_extent
from omnifault.viz._robot import WHEEL_COLOR, RobotGlyph, wheel_centers, wheel_size
from omnifault.viz.plots import _draw_map

if TYPE_CHECKING:
    from omnifault.sim.result import SimResult

#: Colour of the NMPC's predicted horizon.
PREDICTION_COLOR = "#0b7fab"
#: Frame size [px] (multiples of 16, as H.264 wants).
FRAME_WIDTH = 576
FRAME_HEIGHT = 640
_DPI = 96


def frame_indices(n_steps: int, max_frames: int) -> NDArray[np.int64]:
    """Steps to draw: all of them, or ``max_frames`` evenly spaced ones including first and last.

    >>> frame_indices(5, 10).tolist()
    [0, 1, 2, 3, 4]
    >>> frame_indices(601, 3).tolist()
    [0, 300, 600]
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if n_steps <= max_frames:
        return np.arange(n_steps, dtype=np.int64)
    if max_frames == 1:
        return np.array([n_steps - 1], dtype=np.int64)
    # spacing (n-1)/(m-1) >= 1, so the rounded indices are strictly increasing
    return np.round(np.linspace(0, n_steps - 1, max_frames)).astype(np.int64)


class FrameRenderer:
    """Draws frames of one run into numpy RGB buffers, reusing one figure and its artists.

    Parameters
    ----------
    result : SimResult
        The run; uses ``q_true``, ``decided_mode``, ``predicted`` (K, N+1, 3), ``faults``,
        ``params.wheel_angles`` and ``params.body_radius``.
    width, height : int
        Frame size [px].

    Attributes
    ----------
    robot : RobotGlyph
        The robot's artists; ``robot.wheels[j]`` is wheel ``j + 1``'s polygon.
    ax : Axes
        The map axes (equal aspect, fixed limits).
    """

    def __init__(
        self, result: SimResult, width: int = FRAME_WIDTH, height: int = FRAME_HEIGHT
    ) -> None:
        check_result(result)
        if width < 128 or height < 128:
            raise ValueError(f"frame size must be at least 128 x 128 px, got {width} x {height}")
        self.result = result
        self.width, self.height = int(width), int(height)
        q = np.asarray(result.q_true, dtype=float)
        self._q = q
        self._events = fault_events(result)
        self._detection = detection_event(result)
        modes = np.asarray(result.decided_mode)
        with style_context(True):
            fig = Figure(figsize=(self.width / _DPI, self.height / _DPI), dpi=_DPI)
            self.canvas = FigureCanvasAgg(fig)
            self.fig = fig
            # a square map in pixels: equal aspect without the layout moving between frames
            side = self.width - 80
            left, bottom = 62 / self.width, (self.height - 46 - side) / self.height
            ax = fig.add_axes((left, bottom, side / self.width, side / self.height))
            self.ax = ax
            _draw_map(ax, result, legend=True, movers=False)
            self.movers = MoverArtists(ax, result)
            self._set_limits()
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")

            # one line per run of equal decided mode, each cut at the current step per frame
            self._runs = list(mode_runs(modes))
            self.path_lines: list[Line2D] = []
            for _, _, m in self._runs:
                line = Line2D([], [], color=mode_color(m), lw=2.2, solid_capstyle="round",
                              zorder=4, animated=True)  # fmt: skip
                ax.add_line(line)
                self.path_lines.append(line)
            self.fault_marker = Line2D([], [], ls="none", marker="*", ms=14, color=FAULT_COLOR,
                                       mec="white", mew=0.8, zorder=9, animated=True)  # fmt: skip
            ax.add_line(self.fault_marker)
            self.detect_marker = Line2D([], [], ls="none", marker="D", ms=7, color=DETECT_COLOR,
                                        mec="white", mew=0.8, zorder=9, animated=True)  # fmt: skip
            ax.add_line(self.detect_marker)
            self.prediction = Line2D([], [], color=PREDICTION_COLOR, lw=1.3, marker=".", ms=3.5,
                                     zorder=6, animated=True)  # fmt: skip
            ax.add_line(self.prediction)
            self.robot = RobotGlyph(ax, result.params, q[0], animated=True, labels=True, zorder=7)
            self.time_text = fig.text(0.02, 0.985, "", ha="left", va="top", fontsize=10,
                                      animated=True)  # fmt: skip
            self.mode_text = fig.text(0.98, 0.985, "", ha="right", va="top", fontsize=10,
                                      animated=True)  # fmt: skip
            fig.text(0.5, 0.945, f"{result.scenario_name}: {result.controller}", ha="center",
                     va="top", fontsize=9, color="0.3")  # fmt: skip
            self._legend(modes)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)
        # blit order: the horizon over the body (it starts at the robot), under the wheels
        self._dynamic = [
            *self.movers.artists,
            *self.path_lines,
            self.fault_marker,
            self.detect_marker,
            self.robot.body,
            self.robot.heading,
            self.prediction,
            *self.robot.wheels,
            *self.robot.labels,
            self.time_text,
            self.mode_text,
        ]

    def _set_limits(self) -> None:
        r = self.result
        pts = [self._q[:, :2], reference_path(r)]
        fp = float(r.footprint_radius)
        for o in r.obstacles:
            if o.moving:
                continue
            rr = o.radius + fp
            pts.append(np.array([[o.x - rr, o.y - rr], [o.x + rr, o.y + rr]]))
        movers = mover_extent(r)
        if movers.size:
            # the movers' paths may run far off: keep them in view only near the robot's area
            near = np.vstack(pts)
            lo_n, hi_n = near.min(axis=0) - 2.0, near.max(axis=0) + 2.0
            pts.append(np.clip(movers, lo_n, hi_n))
        allp = np.vstack(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 1.6 * r.params.body_radius + wheel_size(r.params)[0] + 0.15
        half = 0.5 * float(np.max(hi - lo)) + pad
        c = 0.5 * (lo + hi)
        self.ax.set_xlim(c[0] - half, c[0] + half)
        self.ax.set_ylim(c[1] - half, c[1] + half)

    def _legend(self, modes: NDArray[np.int64]) -> None:
        handles, labels = self.ax.get_legend_handles_labels()
        for m in dict.fromkeys(int(v) for v in modes):
            handles.append(Line2D([], [], color=mode_color(m), lw=2.2))
            labels.append(f"path: {mode_label(m)}")
        handles.append(Line2D([], [], color=PREDICTION_COLOR, lw=1.3, marker=".", ms=3.5))
        labels.append("NMPC prediction")
        for h, text in self.movers.legend_entries():
            handles.append(h)
            labels.append(text)
        if self._events:
            handles.append(Patch(facecolor=FAULT_COLOR, edgecolor="black", lw=0.5))
            labels.append("failed wheel")
            handles.append(Line2D([], [], ls="none", marker="*", ms=10, color=FAULT_COLOR))
            labels.append("where the fault began")
            if detection_event(self.result) is not None:
                handles.append(Line2D([], [], ls="none", marker="D", ms=6, color=DETECT_COLOR))
                labels.append("where it was detected")
        self.fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7.5,
                        frameon=False, borderaxespad=0.3, columnspacing=1.2)  # fmt: skip

    def wheel_colors(self, k: int) -> list[str]:
        """Face colour of each wheel at step ``k`` (red once its fault has begun)."""
        return wheel_colors(self.result, k, healthy=WHEEL_COLOR)

    def data_to_pixel(self, xy: Any) -> NDArray[np.int64]:
        """Row and column ``(M, 2)`` in a frame of the world points ``xy`` ``(M, 2)`` [m]."""
        disp = self.ax.transData.transform(np.atleast_2d(np.asarray(xy, dtype=float)))
        col = np.floor(disp[:, 0]).astype(np.int64)
        row = (self.height - 1 - np.floor(disp[:, 1])).astype(np.int64)
        return np.column_stack([row, col])

    def wheel_pixels(self, k: int) -> NDArray[np.int64]:
        """Row and column ``(N, 2)`` of each wheel's centre in the frame of step ``k``."""
        return self.data_to_pixel(wheel_centers(self.result.params, self._q[k]))

    def update(self, k: int) -> None:
        """Move every dynamic artist to step ``k``."""
        r = self.result
        K = self._q.shape[0]
        if not 0 <= k < K:
            raise ValueError(f"step k must be in 0..{K - 1}, got {k}")
        q = self._q[k]
        for line, (a, b, _) in zip(self.path_lines, self._runs, strict=True):
            stop = min(b + 1, k + 1)  # each run joins the next one's first point
            if stop - a >= 2:
                line.set_data(self._q[a:stop, 0], self._q[a:stop, 1])
            else:
                line.set_data([], [])
        shown = [ev for ev in self._events if ev.step <= k]
        self.fault_marker.set_data(
            [self._q[ev.step, 0] for ev in shown], [self._q[ev.step, 1] for ev in shown]
        )
        det = self._detection
        if det is not None and det.step <= k:
            self.detect_marker.set_data([self._q[det.step, 0]], [self._q[det.step, 1]])
        else:
            self.detect_marker.set_data([], [])
        pred = predicted_horizon(r, k)
        if pred is None:
            self.prediction.set_data([], [])
        else:
            self.prediction.set_data(pred[:, 0], pred[:, 1])
        self.robot.update(q, self.wheel_colors(k))
        self.movers.update(k)
        self.time_text.set_text(f"t = {float(r.t[k]):.1f} s")
        m = int(r.decided_mode[k])
        text = f"decided: {mode_label(m)}"
        c = float(np.asarray(r.clearance)[k])
        if r.obstacles and math.isfinite(c):
            text += f"   clearance {c:.2f} m"
        self.mode_text.set_text(text)
        self.mode_text.set_color(mode_color(m) if m != 0 else "0.15")

    def render(self, k: int) -> NDArray[np.uint8]:
        """Frame of step ``k`` as an ``(height, width, 3)`` uint8 RGB array (a copy)."""
        self.update(k)
        self.canvas.restore_region(self._background)
        for a in self._dynamic:
            self.fig.draw_artist(a)
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.array(buf[:, :, :3])


def _palette_image(frames: list[NDArray[np.uint8]]) -> Image.Image:
    """One 255-colour palette for all frames, so that no colour flickers between frames."""
    key = [FAULT_COLOR, HEALTHY_COLOR, DETECT_COLOR, PREDICTION_COLOR, MOVER_COLOR,
           FORECAST_COLOR, *WHEEL_COLORS, *EXTRA_COLORS, "#ffffff", "#000000"]  # fmt: skip
    swatch = np.array([[np.round(np.array(to_rgba(c)[:3]) * 255) for c in key]], dtype=np.uint8)
    width = frames[0].shape[1]
    swatch = np.repeat(np.repeat(swatch, 8, axis=0), max(1, width // len(key)), axis=1)
    swatch = np.pad(swatch, ((0, 0), (0, width - swatch.shape[1]), (0, 0)), mode="edge")
    sample = np.vstack([*frames, swatch])
    return Image.fromarray(sample).quantize(
        colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )


def _ffmpeg_available() -> bool:
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def animate(
    result: SimResult,
    out_dir: str | Path,
    fps: int = 10,
    max_frames: int = 300,
    *,
    mp4: bool | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """Write ``animation.gif`` (and ``animation.mp4``) of one run into ``out_dir``.

    Each frame shows the robot body (circle of ``params.body_radius``) with its wheels at the
    mounting angles (the failed wheel red from its fault onset on), the driven path so far
    coloured by decided mode, the NMPC's predicted horizon ``result.predicted[k]``, the
    waypoints and the obstacles; a moving obstacle where it truly is, with the last seconds
    of its track faded and the controller's forecast of it over the horizon.

    Parameters
    ----------
    result : SimResult
    out_dir : path
        Created if missing.
    fps : int
        Frames per second of the files, 1..100.
    max_frames : int
        At most this many frames (>= 1); longer runs are subsampled evenly, first and last
        step included.
    mp4 : bool, optional
        Write the MP4 too. Default: when ``imageio-ffmpeg`` is importable. ``True`` without it
        raises ``ValueError``.
    progress : callable, optional
        Called as ``progress(frames_done, frames_total)`` after each frame.

    Returns
    -------
    list of Path
        ``animation.gif`` and, if written, ``animation.mp4``.
    """
    if isinstance(fps, bool) or not isinstance(fps, int | np.integer) or not 1 <= fps <= 100:
        raise ValueError(f"fps must be an integer in 1..100, got {fps!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int | np.integer):
        raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    if max_frames < 1:
        raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    available = _ffmpeg_available()
    if mp4 is None:
        mp4 = available
    elif mp4 and not available:
        raise ValueError("mp4=True needs the imageio-ffmpeg package (pip install omnifault[video])")
    check_result(result)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    renderer = FrameRenderer(result)
    idx = frame_indices(result.n_steps, int(max_frames))
    sample = [renderer.render(int(k)) for k in dict.fromkeys((idx[0], idx[len(idx) // 2], idx[-1]))]
    palette = _palette_image(sample)

    writer = None
    mp4_path = out / "animation.mp4"
    if mp4:
        writer = _open_mp4(mp4_path, renderer.width, renderer.height, int(fps))
    frames: list[Image.Image] = []
    try:
        for i, k in enumerate(idx):
            rgb = renderer.render(int(k))
            frames.append(Image.fromarray(rgb).quantize(palette=palette, dither=Image.Dither.NONE))
            if writer is not None:
                writer.send(rgb.tobytes())
            if progress is not None:
                progress(i + 1, len(idx))
    finally:
        if writer is not None:
            writer.close()
    gif_path = out / "animation.gif"
    frames[0].save(
        gif_path,
        save_all=True,
        append_images=frames[1:],
        duration=int(round(1000.0 / fps)),
        loop=0,
        optimize=False,
    )
    written = [gif_path]
    if writer is not None:
        written.append(mp4_path)
    return written


def _open_mp4(path: Path, width: int, height: int, fps: int) -> Any:
    import imageio_ffmpeg

    try:
        gen = imageio_ffmpeg.write_frames(
            str(path),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=16,
            ffmpeg_log_level="error",
        )
        gen.send(None)
    except (RuntimeError, OSError) as exc:  # no ffmpeg binary for this platform
        warnings.warn(f"animation.mp4 not written: {exc}", RuntimeWarning, stacklevel=3)
        return None
    return gen
