"""Offscreen pictures of an episode: video frames, MP4/GIF files, and wrist-force plots.

MuJoCo picks its GL back end from ``MUJOCO_GL`` when it is *first imported*; headless machines
need ``MUJOCO_GL=egl`` (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0) or
``MUJOCO_GL=osmesa`` (libosmesa6). :func:`gl_available` tells whether a context can be made,
so callers (and tests) can skip cleanly. MP4 needs ``imageio`` and ``imageio-ffmpeg`` (a bundled
ffmpeg, no system package); without them :func:`save_video` writes a GIF through Pillow.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from sim.errors import VideoError
from sim.mujoco.episode import EpisodeResult

__all__ = ["VIDEO_SUFFIXES", "FrameRecorder", "check_video_path", "gl_available",
           "plot_wrenches", "save_video"]

#: The video formats :func:`save_video` writes.
VIDEO_SUFFIXES = (".mp4", ".gif")


def gl_available(width: int = 64, height: int = 48) -> bool:
    """Whether an offscreen ``mujoco.Renderer`` can be created in this process."""
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        with mujoco.Renderer(model, height, width):
            return True
    except Exception:
        return False


class FrameRecorder:
    """An ``on_step`` hook for :func:`sim.mujoco.episode.run_episode` that renders every k-th step.

    Args:
        fps: Frames per simulated second.
        width: Image width, px.
        height: Image height, px.
        camera: A ``mujoco.MjvCamera`` to use; default looks at the handover region.

    Attributes:
        frames: The rendered ``(height, width, 3) uint8`` images.
    """

    def __init__(self, *, fps: float = 25.0, width: int = 480, height: int = 360,
                 camera: mujoco.MjvCamera | None = None) -> None:
        self.fps, self.width, self.height = float(fps), int(width), int(height)
        self.frames: list[np.ndarray] = []
        self._renderer: mujoco.Renderer | None = None
        self._next = 0.0
        if camera is None:
            camera = mujoco.MjvCamera()
            camera.lookat[:] = (0.35, 0.0, 0.2)
            camera.distance, camera.azimuth, camera.elevation = 1.1, 200.0, -25.0
        self.camera = camera

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Render a frame if one is due at ``data.time``."""
        if data.time + 1e-12 < self._next:
            return
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, self.height, self.width)
        self._renderer.update_scene(data, camera=self.camera)
        self.frames.append(self._renderer.render().copy())
        self._next = data.time + 1.0 / self.fps

    def close(self) -> None:
        """Free the GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def save_video(frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 25.0) -> Path:
    """Write frames as MP4 (imageio-ffmpeg) or GIF (Pillow), chosen by the suffix.

    Args:
        frames: ``(H, W, 3) uint8`` images.
        path: ``.mp4`` or ``.gif`` file.
        fps: Frames per second.

    Returns:
        The written path.

    Raises:
        VideoError: For no frames or a suffix other than ``.mp4`` / ``.gif``.
    """
    path = check_video_path(path)
    if not frames:
        raise VideoError(f"no frames to write to {path.name!r}")
    if path.suffix == ".mp4":
        import imageio.v2 as imageio

        with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8) as w:
            for f in frames:
                w.append_data(np.asarray(f))
        return path
    if path.suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f)) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
        return path
    raise AssertionError("unreachable: check_video_path accepted the suffix")


def check_video_path(path: str | Path) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it names a video this module writes.

    Called before an episode runs, so that a bad name is refused before the work is done.

    Raises:
        VideoError: If the suffix is not ``.mp4`` or ``.gif``.
    """
    path = Path(path)
    if path.suffix not in VIDEO_SUFFIXES:
        raise VideoError(
            f"video path must end in {' or '.join(VIDEO_SUFFIXES)}, got {path.name!r}")
    return path


def plot_wrenches(result: EpisodeResult, path: str | Path) -> Path:
    """PNG of the closing hand's TCP force (three components and norm) for every grasp.

    Args:
        result: An episode result.
        path: Output ``.png`` (matplotlib's Agg back end, no display needed).

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    n = max(1, len(result.grasps))
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.4 * n), squeeze=False)
    for ax, (k, g) in zip(axes[:, 0], enumerate(result.grasps), strict=False):
        t = g.times - g.times[0] if len(g.times) else g.times
        for i, label in enumerate(("x", "y (jaw axis)", "z (approach)")):
            ax.plot(t, g.wrenches[:, 3 + i], label=f"f_{label}")
        ax.plot(t, np.linalg.norm(g.wrenches[:, 3:], axis=1), "k--", label="|f|")
        ax.set_title(f"grasp {k + 1}: arm {g.arm}, {g.mode}")
        ax.set_xlabel("time since closing started [s]")
        ax.set_ylabel("TCP force [N]")
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
