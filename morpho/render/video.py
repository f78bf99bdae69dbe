"""Animations of one trial: GIF (pillow) and MP4 (H.264 through the ffmpeg that the
`imageio-ffmpeg` package ships, so it works after `pip install`).

A trial longer than `TARGET_DURATION` plays as a time-lapse: `playback_speed` picks the
smallest whole speed-up that fits it into about that length, printed on every frame ("6x real
time"). Frames are drawn in palette mode (one fixed palette: the drawing colours of `pictures`
and `MUSCLE_LEVELS` steps of the muscle-strain scale), so the GIF needs no colour quantisation
and pillow stores only the rectangle that changed from one frame to the next. Every frame has
a muscle-colour legend and a metre scale. The world-to-pixel transform is `replay.View`, which
the HTML player uses too.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write
from ..errors import DependencyMissing
from . import pictures
from .replay import Replay, View

__all__ = [
    "GIF_FPS",
    "MP4_FPS",
    "MUSCLE_LEVELS",
    "TARGET_DURATION",
    "frame_times",
    "gif",
    "mp4",
    "playback_speed",
    "scale_bar_length",
]

#: Length [s] a GIF or MP4 aims at: a longer trial is sped up to fit (`playback_speed`).
TARGET_DURATION = 15.0
#: GIF frames per second: GIF delays are whole hundredths of a second, and 80 ms is exact.
GIF_FPS = 12.5
MP4_FPS = 30.0
#: Steps of the muscle-strain colour scale in the palette (odd: one step is "at rest").
MUSCLE_LEVELS = 31
#: Called after each frame with (frames done, frames in all).
Progress = Callable[[int, int], None]

_WHITE, _GOAL, _FLOOR_FILL, _FLOOR, _TRACK, _SPRING, _MASS, _BLACK, _GREY = range(9)
_FIXED = (
    (255, 255, 255),
    (215, 240, 215),
    (225, 215, 200),
    pictures.FLOOR_COLOUR,
    (60, 60, 60),
    pictures.SPRING_COLOUR,
    pictures.MASS_COLOUR,
    (0, 0, 0),
    (90, 90, 90),
)
_MUSCLE0 = len(_FIXED)
#: Strains of the palette's muscle colours, from -STRAIN_SCALE to +STRAIN_SCALE.
_LEVEL_STRAINS = np.linspace(-pictures.STRAIN_SCALE, pictures.STRAIN_SCALE, MUSCLE_LEVELS)


def _palette() -> list[int]:
    colours = list(_FIXED) + [
        tuple(c) for c in pictures.muscle_colours(_LEVEL_STRAINS).round().astype(int)
    ]
    flat = [int(v) for c in colours for v in c]
    return flat + [0] * (768 - len(flat))


def _muscle_index(strain: np.ndarray) -> np.ndarray:
    """Palette indices of muscle strains (nearest level; saturating like `muscle_colours`)."""
    s = np.clip(np.asarray(strain) / pictures.STRAIN_SCALE, -1.0, 1.0)
    return _MUSCLE0 + np.rint((s + 1) / 2 * (MUSCLE_LEVELS - 1)).astype(int)


def playback_speed(duration: float, target: float = TARGET_DURATION) -> float:
    """Speed-up of an animation of a `duration`-second trial: 1 up to `target` seconds, else
    the smallest whole number n with duration / n <= target."""
    return 1.0 if duration <= target else float(math.ceil(duration / target - 1e-9))


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """Trial times [s] of the frames: every speed / fps seconds from 0, the last one at
    `t_end` (so that the final pose is shown)."""
    step = speed / fps
    times = np.arange(0.0, t_end - 0.25 * step, step)
    return np.append(times, t_end) if t_end > 0 else np.zeros(1)


def scale_bar_length(scale: float, max_px: float) -> float:
    """The longest of 1, 0.5, 0.2 or 0.1 m (or 2, 5, 10 m) that is at most `max_px` pixels at
    `scale` pixels per metre."""
    for metres in (10.0, 5.0, 2.0, 1.0, 0.5, 0.2, 0.1):
        if metres * scale <= max_px:
            return metres
    return 0.1


def _legend(d: Any, width: int, view: View) -> None:
    """Muscle-colour legend and metre scale in the top-right corner."""
    bar_w, x1 = 90, width - 10
    x0 = x1 - bar_w
    levels = _MUSCLE0 + np.arange(MUSCLE_LEVELS)
    for k, colour in enumerate(levels):
        xa = x0 + bar_w * k / MUSCLE_LEVELS
        d.rectangle([xa, 8, x0 + bar_w * (k + 1) / MUSCLE_LEVELS, 16], fill=int(colour))
    d.text((x0 - 58, 6), "muscle", fill=_BLACK)
    d.text((x0 - 4, 19), "shorter", fill=_BLACK)
    d.text((x1 - 42, 19), "longer", fill=_BLACK)
    metres = scale_bar_length(view.scale, 0.25 * width)
    length = metres * view.scale
    d.line([x1 - length, 42, x1, 42], fill=_BLACK, width=2)
    d.line([x1 - length, 38, x1 - length, 46], fill=_BLACK, width=1)
    d.line([x1, 38, x1, 46], fill=_BLACK, width=1)
    d.text((x1 - length - 30, 36), f"{metres:g} m", fill=_BLACK)


def _frames(replay: Replay, width: int, height: int, fps: float, speed: float) -> Iterator[Any]:
    """Pillow palette-mode images of the trial at `fps` frames per second of playback, `speed`
    times real time."""
    from PIL import Image, ImageDraw

    scene = replay.scene
    sample_times, traj = replay.trial.recording(finite=True)
    n = len(sample_times)
    view = View.fit(scene, traj, width, height)
    com_px = view.px(np.einsum("m,nmd->nd", scene.weights, traj))
    times = frame_times(float(sample_times[n - 1]), fps, speed)
    e = scene.edges.tolist()
    ns = scene.n_springs
    goal_px = view.px(
        np.array([[scene.goal.x_min, scene.goal.y_max], [scene.goal.x_max, scene.goal.y_min]])
    )
    floor_y = view.px(np.array([0.0, 0.0]))[1]
    caption = replay.caption().replace("×", "x")  # pillow's default font has no "×"
    pace = "real time" if speed == 1 else f"{speed:g}x real time"
    lw = max(2, round(0.02 * view.scale))
    # What does not move is drawn once (text rendering is most of a frame's cost).
    background = Image.new("P", (width, height), _WHITE)
    background.putpalette(_palette())
    d = ImageDraw.Draw(background)
    (gx0, gy0), (gx1, gy1) = goal_px
    d.rectangle([gx0, max(gy0, -1), gx1, min(gy1, height + 1)], fill=_GOAL)
    if scene.floor:
        d.rectangle([0, floor_y, width, height], fill=_FLOOR_FILL)
        d.line([0, floor_y, width, floor_y], fill=_FLOOR, width=2)
    d.text((8, 20), caption, fill=_BLACK)
    d.text((8, 34), replay.title, fill=_GREY)
    _legend(d, width, view)
    track = [tuple(c) for c in com_px.tolist()]
    for t in times:
        i = int(np.clip(np.searchsorted(sample_times, t - 1e-9), 0, n - 1))
        pos = traj[i]
        p = view.px(pos).tolist()
        img = background.copy()
        d = ImageDraw.Draw(img)
        if i > 0:
            d.line(track[: i + 1], fill=_TRACK, width=1)
        for a, b in e[:ns]:
            d.line([tuple(p[a]), tuple(p[b])], fill=_SPRING, width=1)
        colours = _muscle_index(pictures.muscle_strain(scene, pos))
        for (a, b), c in zip(e[ns:], colours, strict=True):
            d.line([tuple(p[a]), tuple(p[b])], fill=int(c), width=lw)
        for (x, y), r in zip(p, scene.radii * view.scale, strict=True):
            r = max(r, 2.0)
            d.ellipse([x - r, y - r, x + r, y + r], fill=_MASS)
        cx, cy = track[i]
        d.line([cx - 5, cy - 5, cx + 5, cy + 5], fill=_BLACK, width=2)
        d.line([cx - 5, cy + 5, cx + 5, cy - 5], fill=_BLACK, width=2)
        d.text((8, 6), f"t = {sample_times[i]:6.2f} s   {pace}", fill=_BLACK)
        yield img


def _duration(replay: Replay) -> float:
    """Recorded time [s] of the trial (up to its last finite sample)."""
    return float(replay.trial.recording(finite=True)[0][-1])


def gif(
    replay: Replay,
    path: Path,
    *,
    width: int = 640,
    height: int = 320,
    fps: float = GIF_FPS,
    speed: float | None = None,
    progress: Progress | None = None,
) -> None:
    """Write an animated GIF of the trial at `speed` x real time (default `playback_speed`:
    about `TARGET_DURATION` seconds long)."""
    speed = playback_speed(_duration(replay)) if speed is None else speed
    frames = []
    total = len(frame_times(_duration(replay), fps, speed))
    for img in _frames(replay, width, height, fps, speed):
        frames.append(img)
        if progress:
            progress(len(frames), total)
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=True,  # drops the palette entries no frame uses: 20-25 % smaller here
    )
    atomic_write(Path(path), buf.getvalue())


def mp4(
    replay: Replay,
    path: Path,
    *,
    width: int = 960,
    height: int = 480,
    fps: float = MP4_FPS,
    speed: float | None = None,
    progress: Progress | None = None,
) -> None:
    """Write an H.264 MP4 of the trial (speed as for `gif`), with the ffmpeg of imageio-ffmpeg."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise DependencyMissing(
            "MP4 needs the imageio-ffmpeg package: pip install imageio-ffmpeg"
        ) from None
    speed = playback_speed(_duration(replay)) if speed is None else speed
    path = Path(path)
    width, height = width // 2 * 2, height // 2 * 2
    total = len(frame_times(_duration(replay), fps, speed))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".mp4")
    os.close(fd)
    try:
        writer = imageio_ffmpeg.write_frames(
            tmp,
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=["-preset", "veryfast"],  # as small as "medium" here, faster
        )
        writer.send(None)  # start ffmpeg
        rgb = np.array(_palette(), dtype=np.uint8).reshape(256, 3)
        try:
            for k, img in enumerate(_frames(replay, width, height, fps, speed), 1):
                writer.send(rgb[np.asarray(img)].tobytes())
                if progress:
                    progress(k, total)
        finally:
            writer.close()
        atomic_write(path, Path(tmp).read_bytes())
    finally:
        Path(tmp).unlink(missing_ok=True)
