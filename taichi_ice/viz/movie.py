"""Movies and contact sheets of a run's fields (``taichi-ice render RUN --movie`` and
``--sheet``).

The fields are read one record at a time from the run directory (``fields.nc`` and the
record files after it, opened lazily), so the memory does not grow with the number of
frames: a first pass takes the colour range of the field over the whole run (so the
frames compare), the second draws each record as :func:`taichi_ice.viz.render.draw_field`
does, turns the figure into RGB pixels and hands them to the writer, which keeps nothing
of earlier frames:

* :class:`FFmpegWriter`: an MP4 (H.264, yuv420p) through ``ffmpeg`` when it is on the PATH,
  the frames piped to it raw;
* :class:`GifWriter`: otherwise an animated GIF through Pillow, written frame by frame
  (each frame quantised to its own 256-colour table; Pillow's ``save_all`` would hold
  every frame until the end).

:func:`contact_sheet`: all the frames of a field on one page, small, with one colour
bar, for a quick look at a run.
"""
import gc
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .style import DEFAULT, FigureOptions, RunStyle, colorbar, field_norm, figure, save


def field_range(ds, field: str, factor: float = 1.0) -> tuple[float, float]:
    """(min, max) of a field over every record, reading one record at a time."""
    lo, hi = math.inf, -math.inf
    for k in range(ds.sizes["time"]):
        if field == "speed":
            v = np.hypot(ds["u"].isel(time=k).values, ds["v"].isel(time=k).values)
        else:
            v = np.asarray(ds[field].isel(time=k).values, float)
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    if not math.isfinite(hi):
        return 0.0, 1.0
    return lo * factor, hi * factor


def run_style(ds, cfg: dict, opts: FigureOptions) -> RunStyle:
    """The run's style, its thickness unit from the thickest record (read one at a
    time)."""
    top = field_range(ds, "thickness")[1] if "thickness" in ds else None
    return RunStyle(cfg, None, opts, thickness_max=top)


def figure_rgb(fig) -> np.ndarray:
    """The figure's pixels, (height, width, 3) uint8; closes the figure."""
    import matplotlib.pyplot as plt
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return rgb


class FFmpegWriter:
    """An MP4 through ffmpeg: raw RGB frames on its standard input."""
    kind = "MP4 (H.264) through ffmpeg"
    suffix = ".mp4"

    def __init__(self, path: Path, fps: float, ffmpeg: str):
        self.path, self.fps, self.ffmpeg = Path(path), float(fps), ffmpeg
        self.proc = None

    def add(self, rgb: np.ndarray) -> None:
        h, w = rgb.shape[:2]
        if self.proc is None:
            self.size = (w, h)
            self.proc = subprocess.Popen(
                [self.ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo",
                 "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{self.fps:g}", "-i", "-",
                 "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
                 "-pix_fmt", "yuv420p", str(self.path)], stdin=subprocess.PIPE)
        if (w, h) != self.size:
            raise ValueError(f"frame of {w}x{h} pixels after frames of {self.size}")
        self.proc.stdin.write(np.ascontiguousarray(rgb).tobytes())

    def close(self) -> None:
        if self.proc is not None:
            self.proc.stdin.close()
            if self.proc.wait() != 0:
                raise RuntimeError(f"ffmpeg failed writing {self.path} "
                                   f"(exit {self.proc.returncode})")


class GifWriter:
    """An animated GIF through Pillow, one frame at a time."""
    kind = "animated GIF through Pillow (ffmpeg is not on the PATH)"
    suffix = ".gif"

    def __init__(self, path: Path, fps: float):
        self.path = Path(path)
        self.duration = int(round(1000.0 / float(fps)))       # ms a frame
        self.fp = None

    def add(self, rgb: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image
        im = Image.fromarray(np.ascontiguousarray(rgb)).quantize(
            colors=256, method=Image.Quantize.MEDIANCUT)
        if self.fp is None:
            self.fp = open(self.path, "wb")
            header, _ = GifImagePlugin.getheader(im, im.getpalette(),
                                                 {"loop": 0, "duration": self.duration})
            self.fp.write(b"".join(header))
        for chunk in GifImagePlugin.getdata(im, offset=(0, 0), duration=self.duration,
                                            loop=0, include_color_table=True):
            self.fp.write(chunk)

    def close(self) -> None:
        if self.fp is not None:
            self.fp.write(b";")                  # the GIF trailer
            self.fp.close()


def movie_writer(path_stem: Path, fps: float, ffmpeg: str | None = "auto"):
    """An :class:`FFmpegWriter` when ffmpeg is on the PATH (``ffmpeg``: "auto", a path,
    or None for the GIF), else a :class:`GifWriter`; the file is ``path_stem`` with the
    writer's suffix."""
    exe = shutil.which("ffmpeg") if ffmpeg == "auto" else ffmpeg
    if exe:
        return FFmpegWriter(Path(path_stem).with_suffix(".mp4"), fps, exe)
    return GifWriter(Path(path_stem).with_suffix(".gif"), fps)


def write_movie(ds, cfg: dict, out: Path, field: str = "thickness", fps: float = 4.0,
                opts: FigureOptions = DEFAULT, progress: bool = True, ffmpeg="auto",
                say=print) -> Path:
    """``movie_<field>.mp4`` (or ``.gif``) of every record of ``ds`` (a lazily opened
    fields dataset) in ``out``; ``say`` gets the one line naming the writer."""
    from .render import draw_field
    style = run_style(ds, cfg, opts)
    factor, _ = style.units(field)
    vrange = field_range(ds, field, factor)
    if field in ("thickness", "ice_thickness", "concentration", "speed"):
        vrange = (0.0, max(vrange[1], 1e-6))
    writer = movie_writer(Path(out) / f"movie_{field}", fps, ffmpeg)
    say(f"{writer.path.name}: {writer.kind}, {ds.sizes['time']} frames at {fps:g} per second")
    n = ds.sizes["time"]
    from tqdm import tqdm
    try:
        for k in tqdm(range(n), desc="frames", unit="frame", disable=not progress,
                      leave=False):
            rec = ds.isel(time=[k]).load()
            writer.add(figure_rgb(draw_field(rec, 0, style, field, vrange)))
            del rec
            gc.collect()       # a figure is a web of cycles: free each before the next
    finally:
        writer.close()
    return writer.path


def contact_sheet(ds, cfg: dict, out: Path, field: str = "thickness",
                  opts: FigureOptions = DEFAULT, max_frames: int = 64) -> Path:
    """``sheet_<field>.<fmt>``: the field at every record (at most ``max_frames``,
    evenly spread) on one page, one colour bar, each panel titled with its time."""
    from .maps import land_overlay, map_frame, seconds
    from .render import map_coords
    style = run_style(ds, cfg, opts)
    factor, _ = style.units(field)
    n = ds.sizes["time"]
    picks = sorted(set(np.linspace(0, n - 1, min(n, max_frames)).round().astype(int)))
    lo, hi = field_range(ds, field, factor)
    cmap, norm = field_norm(field, [lo, hi])
    cols = math.ceil(math.sqrt(len(picks)))
    rows = math.ceil(len(picks) / cols)
    fig, axes = figure(opts, rows, cols, size=(2.2 * cols + 1.2, 2.2 * rows + 0.8),
                       squeeze=False, layout="constrained")
    t = seconds(ds)
    x, y = map_coords(ds)
    pc = None
    for ax, k in zip(axes.ravel(), picks):
        rec = ds.isel(time=k).load()
        val = (np.hypot(rec["u"].values, rec["v"].values) if field == "speed"
               else np.asarray(rec[field].values, float))
        ice = np.nan_to_num(rec["concentration"].values) > 1e-3 if "concentration" in rec \
            else np.ones(val.shape, bool)
        ax.set_facecolor("0.85")
        pc = ax.pcolormesh(x, y, np.where(ice, val * factor, np.nan),
                           shading="nearest", cmap=cmap, norm=norm)
        land_overlay(ax, rec, x, y)
        map_frame(ax, cfg, coast=False)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("")
        ax.set_ylabel("")
        for txt in list(ax.texts):
            txt.remove()
        ax.set_title(style.when(float(t[k])), fontsize=7)
    for ax in axes.ravel()[len(picks):]:
        ax.set_visible(False)
    if pc is not None:
        colorbar(fig, pc, axes, style.label(field), shrink=0.8)
    fig.suptitle(f"{style.name}: {len(picks)} of {n} records")
    return save(fig, Path(out) / f"sheet_{field}.png", opts)
