"""Rollout videos of ``dsd-bench run --video N``: an MP4 of each of the first ``N`` episodes of every task.

A :class:`Film` watches one episode: after the reset and after every step it renders the suite's render camera
(:attr:`~dsd_bench.suites.suite.Suite.render_camera`, a camera of the env's MuJoCo model, rendered by a renderer
of its own, so a policy that sees only the state is filmed the same way) at :attr:`VideoSpec.size` pixels square,
adds a header (suite, task, episode, seed and the instruction) and a footer (the step; at the end the outcome,
held for one second: ``SUCCESS`` in green, ``FAILURE (termination)`` in red), draws LightTrack's target path and
the executed marker path over the image (an env with ``vertices`` and ``marker_path``), and streams each frame to
an H.264 encoder (``imageio-ffmpeg``'s ffmpeg, ``yuv420p``, ``+faststart``: what a browser plays). The worker
that played the episode returns the MP4 as bytes, so Ray actors on other machines need no shared disk; the harness
writes it to ``videos/`` of the run directory (:func:`video_name`) and names it in the record's ``video`` field.

Rendering reads the simulation and never changes it: a filmed episode records what an unfilmed one does, but for
``video``. The encoder is the optional ``[video]`` extra: without it :func:`require_encoder` raises
:class:`~dsd_bench.errors.MissingDependencyError`, before a run writes anything.

>>> spec = VideoSpec(episodes=2, camera="front")
>>> spec.films((0, 1, 123)), spec.films((0, 2, 456)), video_name(3, 1)
(True, False, 'videos/task003-episode0001.mp4')
>>> import numpy as np
>>> mp4 = encode_mp4([np.zeros((64, 64, 3), np.uint8)] * 5, fps=10)
>>> mp4[4:8]
b'ftyp'
"""

from __future__ import annotations

import os
import tempfile
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

from dsd_bench.errors import ArgumentTypeError, DSDBenchError, MissingDependencyError, OutOfRangeError, UsageError

__all__ = ["VideoSpec", "Film", "FilmedEnv", "VideoError", "video_name", "encode_mp4", "require_encoder",
           "check_filmable", "VIDEO_DIR", "HEADER", "FOOTER"]

VIDEO_DIR = "videos"
HEADER, FOOTER = 34, 20
"""pixel rows above the camera image (two lines: the episode, the instruction) and below it (step, outcome)"""
OUTCOME_SECONDS = 1.0
"""how long the last frame is held with the outcome"""
_SIZES = (64, 480)
_COLOURS = {"text": (235, 235, 235), "dim": (160, 160, 160), "success": (60, 200, 90), "failure": (235, 80, 70),
            "target": (0, 220, 255), "trail": (255, 60, 200), "band": (18, 18, 18)}


class VideoError(DSDBenchError, RuntimeError):
    """A rollout video could not be rendered or encoded."""


def video_name(task_id: int, episode: int) -> str:
    """The path, relative to the run directory, of the video of episode ``episode`` of task ``task_id``."""
    return f"{VIDEO_DIR}/task{int(task_id):03d}-episode{int(episode):04d}.mp4"


def require_encoder(what: str = "--video"):
    """The ``imageio_ffmpeg`` module, else :class:`~dsd_bench.errors.MissingDependencyError` naming the extra."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise MissingDependencyError.needs(what, "imageio-ffmpeg", "video", detail=str(exc)) from None
    return imageio_ffmpeg


@dataclass(frozen=True)
class VideoSpec:
    """What a run films: the first ``episodes`` episodes of every task, from ``camera``, ``size`` pixels square."""

    episodes: int
    """episodes filmed per task: those whose index is below it"""
    camera: str
    """the camera of the env's MuJoCo model that is filmed"""
    size: int = 256
    """width and height of the camera image in pixels (even, 64..480); the frame adds the header and footer rows"""
    planned: tuple = ()
    """the run's ``(task_id, episode, seed)`` to film (:meth:`filming`): those of its episodes below ``episodes``"""

    def __post_init__(self):
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise OutOfRangeError(f"video episodes: expected an integer >= 1 (episodes filmed per task), received "
                                  f"{self.episodes!r}")
        if not isinstance(self.camera, str) or not self.camera:
            raise ArgumentTypeError(f"video camera: expected a camera name, received {self.camera!r}")
        low, high = _SIZES
        if isinstance(self.size, bool) or not isinstance(self.size, int) or not low <= self.size <= high \
                or self.size % 2:
            raise OutOfRangeError(f"video size: expected an even number of pixels in {low}..{high} (the scenes' "
                                  f"offscreen buffers are 640 x 480), received {self.size!r}")

    def films(self, item) -> bool:
        """Whether episode ``item = (task_id, episode, seed)`` is filmed."""
        return item[1] < self.episodes

    def filming(self, planned) -> "VideoSpec":
        """This spec with :attr:`planned` the items of ``planned`` that it films."""
        return dataclasses.replace(self, planned=tuple(tuple(p) for p in planned if self.films(p)))

    def episode_of(self, task_id: int, seed) -> int | None:
        """The episode index of the planned item of task ``task_id`` reset with ``seed``, else ``None``."""
        return next((e for t, e, s in self.planned if t == task_id and s == seed), None)


def check_filmable(suite, episodes: int, size: int = 256) -> VideoSpec:
    """The :class:`VideoSpec` of ``--video episodes`` on ``suite``, once the encoder and a render camera are there.

    >>> from dsd_bench.suites.suite import get_suite
    >>> check_filmable(get_suite("lighttrack"), 1).camera
    'front'
    """
    require_encoder()
    camera = getattr(suite, "render_camera", None)
    if camera is None:
        raise UsageError(f"--video: suite {suite.name!r} names no render camera (Suite.render_camera); expected a "
                         "suite whose env exposes a MuJoCo model with such a camera (lighttrack, libero-*, bridge)")
    return VideoSpec(episodes, camera, size)


def _writer(path: str, width: int, height: int, fps: float):
    imageio_ffmpeg = require_encoder()
    gen = imageio_ffmpeg.write_frames(
        path, (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=None,
        macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-crf", "26", "-threads", "1", "-movflags", "+faststart"])
    gen.send(None)
    return gen


def encode_mp4(frames, fps: float) -> bytes:
    """``frames`` (``(h, w, 3)`` uint8 arrays of one even size) as the bytes of an H.264 MP4 at ``fps``."""
    frames = [np.ascontiguousarray(f, np.uint8) for f in frames]
    if not frames or any(f.ndim != 3 or f.shape[2] != 3 or f.shape != frames[0].shape for f in frames):
        raise VideoError(f"encode_mp4: expected one or more (h, w, 3) uint8 frames of one size, received shapes "
                         f"{sorted({f.shape for f in frames})}")
    h, w = frames[0].shape[:2]
    if h % 2 or w % 2:
        raise VideoError(f"encode_mp4: expected an even width and height (yuv420p), received {w} x {h}")
    fd, path = tempfile.mkstemp(suffix=".mp4")
    os.close(fd)
    try:
        gen = _writer(path, w, h, fps)
        for f in frames:
            gen.send(f)
        gen.close()
        return Path(path).read_bytes()
    finally:
        os.unlink(path)


def _font(size: int):
    import matplotlib
    from PIL import ImageFont

    return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)


class Film:
    """The video of one episode ``item = (task_id, episode, seed)`` of ``suite`` (see the module docstring).

    Call :meth:`frame` after the reset and after every step, then :meth:`finish` once (the MP4's bytes), or
    :meth:`close` to drop it.
    """

    def __init__(self, spec: VideoSpec, suite, item):
        require_encoder()
        self.spec, self.item = spec, tuple(item)
        task_id, episode, seed = self.item
        # the first that fits the frame's width: small videos get the short forms
        self.heads = (f"{suite.name} · task {task_id} · episode {episode} · seed {seed}",
                      f"task {task_id} · episode {episode} · seed {seed}", f"task {task_id} · ep {episode}")
        self.instruction = str(suite.tasks[task_id])
        self.width, self.height = spec.size, spec.size + HEADER + FOOTER
        self._renderer = self._writer = self._path = self._last = self._header = None
        self._fps = 20.0
        scale = max(0.75, min(1.0, spec.size / 256))
        self._fonts = (_font(round(11 * scale)), _font(round(10 * scale)))

    def _open(self, env) -> None:
        from dsd_bench.envs.core.render import CameraRenderer, camera_intrinsics

        u = env.unwrapped
        model = getattr(u, "model", None)
        if model is None or not hasattr(u, "data"):
            raise VideoError(f"--video: the env {type(u).__name__} has no MuJoCo model and data to film "
                             f"camera {self.spec.camera!r} from")
        try:
            cam = model.camera(self.spec.camera).id
        except KeyError:
            raise VideoError(f"--video: the env {type(u).__name__} has no camera {self.spec.camera!r} "
                             f"(its cameras: {[model.camera(i).name for i in range(model.ncam)]})") from None
        self._cam, self._model = cam, model
        self._K = camera_intrinsics(model, cam, self.spec.size, self.spec.size)
        self._renderer = CameraRenderer(model, cam, self.spec.size, self.spec.size)
        self._fps = float((getattr(u, "metadata", None) or {}).get("render_fps") or 20.0)
        fd, self._path = tempfile.mkstemp(suffix=".mp4")
        os.close(fd)
        self._writer = _writer(self._path, self.width, self.height, self._fps)

    def _paths(self, u) -> list:
        """``(points (n, 2), colour, closed)`` to draw over the image: LightTrack's target and executed path."""
        from dsd_bench.envs.core.render import project_points

        if not (hasattr(u, "vertices") and hasattr(u, "marker_path")):
            return []
        d = u.data
        pos, rot = d.cam_xpos[self._cam], d.cam_xmat[self._cam].reshape(3, 3)
        project = lambda p: project_points(np.asarray(p, float), pos, rot, self._K)  # noqa: E731
        return [(project(u.vertices), _COLOURS["target"], True), (project(u.marker_path), _COLOURS["trail"], False)]

    def _fitted(self, draw, text: str, font) -> str:
        """``text``, cut with an ellipsis to fit the frame's width."""
        limit = self.width - 12
        if draw.textlength(text, font=font) <= limit:
            return text
        while text and draw.textlength(text + "…", font=font) > limit:
            text = text[:-1]
        return text.rstrip() + "…"

    def _compose(self, image: np.ndarray, paths, step: int, outcome: tuple | None) -> np.ndarray:
        from PIL import Image, ImageDraw

        big, small = self._fonts
        if self._header is None:   # the same for every frame: drawn once
            self._header = Image.new("RGB", (self.width, self.height), _COLOURS["band"])
            draw = ImageDraw.Draw(self._header)
            head = next((h for h in self.heads if draw.textlength(h, font=big) <= self.width - 12), self.heads[-1])
            draw.text((6, 3), self._fitted(draw, head, big), font=big, fill=_COLOURS["text"])
            draw.text((6, 19), self._fitted(draw, self.instruction, small), font=small, fill=_COLOURS["dim"])
        canvas = self._header.copy()
        canvas.paste(Image.fromarray(image), (0, HEADER))
        draw = ImageDraw.Draw(canvas)
        for points, colour, closed in paths:
            xy = [(float(x), float(y) + HEADER) for x, y in points]
            if len(xy) > 1:
                draw.line(xy + xy[:1] if closed else xy, fill=colour, width=2 if closed else 1)
        foot = self.height - FOOTER + 3
        draw.text((6, foot), f"step {step}", font=big, fill=_COLOURS["text"])
        if outcome is not None:
            success, why = outcome
            label, colour = ("SUCCESS", _COLOURS["success"]) if success else (f"FAILURE ({why})", _COLOURS["failure"])
            draw.rectangle((0, HEADER, self.width - 1, HEADER + self.spec.size - 1), outline=colour, width=3)
            draw.text((self.width - 6 - draw.textlength(label, font=big), foot), label, font=big, fill=colour)
        return np.asarray(canvas)

    def frame(self, env, step: int) -> None:
        """Render, overlay and encode the frame of ``env`` after ``step`` steps (0: the reset)."""
        if self._writer is None:
            self._open(env)
        u = env.unwrapped
        self._last = (self._renderer.render(u.data), self._paths(u), step)
        self._writer.send(self._compose(*self._last, outcome=None))

    def finish(self, success: bool, termination: str) -> bytes:
        """Hold the last frame with the outcome for :data:`OUTCOME_SECONDS`; the MP4 as bytes."""
        if self._last is None:
            raise VideoError(f"--video: episode {self.item} has no frame to finish (frame() was never called)")
        last = self._compose(*self._last, outcome=(bool(success), str(termination)))
        for _ in range(max(1, round(self._fps * OUTCOME_SECONDS))):
            self._writer.send(last)
        try:
            self._writer.close()
            self._writer = None
            return Path(self._path).read_bytes()
        finally:
            self.close()

    def close(self) -> None:
        """Drop the encoder, the renderer and the temporary file (safe to call more than once)."""
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # noqa: BLE001 -- an aborted film: the encoder's complaint is of no use
                pass
            self._writer = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._path is not None:
            Path(self._path).unlink(missing_ok=True)
            self._path = None


class FilmedEnv(gym.Wrapper):
    """``env`` (of task ``task_id``), filming each episode that :attr:`VideoSpec.planned` names: a reset with a
    planned item's seed starts its :class:`Film`, every step adds a frame, and the step that ends the episode
    finishes it into ``finished[(task_id, seed)]`` (the MP4's bytes). A reset with another seed films nothing; an
    episode played again from its start (a policy that could not be called) starts its film again. Observations,
    rewards and infos pass through unchanged."""

    def __init__(self, env, video: VideoSpec, suite, task_id: int, finished: dict):
        super().__init__(env)
        self.video, self.suite, self.task_id, self.finished = video, suite, int(task_id), finished
        self._film, self._key, self._steps = None, None, 0

    def _drop(self) -> None:
        if self._film is not None:
            self._film.close()
        self._film = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._drop()
        episode = self.video.episode_of(self.task_id, seed)
        if episode is not None:
            self._film, self._key, self._steps = Film(self.video, self.suite, (self.task_id, episode, seed)), \
                (self.task_id, seed), 0
            self._film.frame(self.env, 0)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._film is not None:
            self._steps += 1
            self._film.frame(self.env, self._steps)
            if terminated or truncated:
                from dsd_bench.harness.workers import _termination

                film, self._film = self._film, None
                self.finished[self._key] = film.finish(*_termination(terminated, info))
        return obs, reward, terminated, truncated, info

    def close(self):
        self._drop()
        return super().close()
