"""The contact sheet of a generated family: per object a top view and a side view, to scale,
with the bumper where the object starts, the perception ROI, the centre of mass and the
dimensions labelled (docs/family.md)."""

import math
from pathlib import Path

import numpy as np

from drake_push.io import save_figure
from drake_push.sim.family import BUMPER_BOTTOM, BUMPER_TOP, ROI_TOP, ObjectSpec
from drake_push.sim.family_io import COLORS
from drake_push.sim.world import BUMPER_HALF_WIDTH

PER_PAGE = 24
"""Objects per PNG page (4 per row, each a top and a side view)."""
PER_ROW = 4
ROI_DEPTH = 0.32
"""Depth (m) of the perception ROI ahead of the bumper face (docs/index.md, Conventions)."""
ROI_BOTTOM = 0.10
"""Bottom of the perception ROI above the floor (m)."""
BUMPER_DEPTH = 0.10

_LIMITS_X = (-0.85, 0.75)
_LIMITS_Y = (-0.70, 0.70)
_LIMITS_Z = (0.0, 1.12)


def _rgb(shape_class: str):
    return tuple(float(v) for v in COLORS[shape_class].split())


def _dimension_text(spec: ObjectSpec) -> str:
    d = spec.dimensions
    names = {"box": ("depth", "width"), "cylinder": ("radius",),
             "l_shape": ("depth", "width", "arm_x", "arm_y"),
             "t_shape": ("bar_width", "bar_depth", "stem_length", "stem_width"),
             "triangular_prism": ("side",), "hexagonal_prism": ("radius",)}[spec.shape_class]
    short = {"depth": "d", "width": "w", "radius": "r", "arm_x": "ax", "arm_y": "ay",
             "bar_width": "bar", "bar_depth": "bd", "stem_length": "stem", "stem_width": "sw",
             "side": "side"}
    text = " ".join(f"{short[n]} {d[n]:.2f}" for n in names)
    if "turns" in d:
        text += f"\nturned {90 * d['turns']}°"
    elif "rotation_deg" in d:
        text += f", turned {d['rotation_deg']:.0f}°"
    return text


def _draw(top, side, spec: ObjectSpec, gap: float) -> None:
    import matplotlib.patches as patches

    color = _rgb(spec.shape_class)
    outlines = [p.footprint() for p in spec.parts if p.z_range()[0] == 0.0]
    allpts = np.vstack(outlines)
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    face = lo[0] - gap  # the bumper face, in the model frame
    lateral = 0.5 * (lo[1] + hi[1])  # the world centres the footprint on the bumper
    top.add_patch(patches.Rectangle((face, lateral - BUMPER_HALF_WIDTH),
                                    ROI_DEPTH, 2 * BUMPER_HALF_WIDTH, color="0.9", zorder=0))
    top.add_patch(patches.Rectangle((face - BUMPER_DEPTH, lateral - BUMPER_HALF_WIDTH),
                                    BUMPER_DEPTH, 2 * BUMPER_HALF_WIDTH, color="0.35"))
    for outline in outlines:
        top.add_patch(patches.Polygon(outline, closed=True, facecolor=color, edgecolor="k",
                                      linewidth=0.6))
    side.add_patch(patches.Rectangle((face, ROI_BOTTOM), ROI_DEPTH, ROI_TOP - ROI_BOTTOM,
                                     color="0.9", zorder=0))
    side.add_patch(patches.Rectangle((face - BUMPER_DEPTH, BUMPER_BOTTOM), BUMPER_DEPTH,
                                     BUMPER_TOP - BUMPER_BOTTOM, color="0.35"))
    for part in spec.parts:
        x = part.footprint()[:, 0]
        z0, z1 = part.z_range()
        side.add_patch(patches.Rectangle((x.min(), z0), x.max() - x.min(), z1 - z0,
                                         facecolor=color, edgecolor="k", linewidth=0.6))
    for axes, (u, v) in ((top, spec.com[:2]), (side, (spec.com[0], spec.com[2]))):
        axes.plot([u], [v], marker="x", color="k", markersize=6, mew=1.5)
    side.axhline(ROI_TOP, color="0.6", linestyle="--", linewidth=0.6)
    top.text(0.02, 0.02, f"{hi[0] - lo[0]:.2f} × {hi[1] - lo[1]:.2f} m", fontsize=7,
             transform=top.transAxes)
    top.set_xlabel(_dimension_text(spec), fontsize=6.5, labelpad=1)
    side.text(0.98, 0.93, f"h {spec.height:.2f} m", fontsize=7, ha="right",
              transform=side.transAxes)
    side.text(0.98, 0.02, f"μ {spec.friction.object_ground:.2f}/"
                          f"{spec.friction.object_robot:.2f}", fontsize=7, ha="right",
              transform=side.transAxes)
    top.set_title(f"{spec.name.split('_')[1]} {spec.shape_class}", fontsize=8, loc="left")
    side.set_title(f"{spec.mass:.1f} kg, CoM ({spec.com[0]:+.2f}, {spec.com[1]:+.2f})",
                   fontsize=7.5, loc="left")
    for axes, ylim in ((top, _LIMITS_Y), (side, _LIMITS_Z)):
        axes.set_xlim(*_LIMITS_X)
        axes.set_xticks([-0.5, 0.0, 0.5])
        axes.set_ylim(*ylim)
        axes.set_aspect("equal")
        axes.tick_params(labelsize=6, length=2)


def contact_sheet(specs, out_path, gap: float = 0.01) -> list[Path]:
    """Writes the contact sheet of `specs` to `out_path` (PNG), PER_PAGE objects a page: the
    first page at `out_path`, the others beside it as `<stem>_02.png`, ...; returns the pages.
    Top views (x: push direction, y: left) and side views (x, z) share one scale (m); the dark
    bar is the bumper where the object starts, the grey area the ROI, × the centre of mass,
    the dashed line the ROI's top."""
    import matplotlib.pyplot as plt

    specs = list(specs)
    out_path = Path(out_path)
    pages = []
    for page in range(max(1, math.ceil(len(specs) / PER_PAGE))):
        chunk = specs[page * PER_PAGE:(page + 1) * PER_PAGE]
        rows = max(1, math.ceil(len(chunk) / PER_ROW))
        figure, axes = plt.subplots(rows, 2 * PER_ROW, figsize=(2.2 * 2 * PER_ROW, 2.5 * rows + 0.3),
                                    squeeze=False)
        for k, axis in enumerate(axes.flat):
            if k // 2 >= len(chunk):
                axis.axis("off")
        for k, spec in enumerate(chunk):
            row, col = divmod(k, PER_ROW)
            _draw(axes[row, 2 * col], axes[row, 2 * col + 1], spec, gap)
        figure.suptitle("procedural object family: top view (x push, y left) and side view "
                        "(x, z), m; bumper dark, ROI grey, × centre of mass", fontsize=9)
        figure.tight_layout(rect=(0, 0, 1, 0.97))
        path = out_path if page == 0 else out_path.with_name(
            f"{out_path.stem}_{page + 1:02d}{out_path.suffix}")
        save_figure(figure, path)
        plt.close(figure)
        pages.append(path)
    return pages
