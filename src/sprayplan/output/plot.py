"""plan.png: the field, obstacles, target pieces, unsprayable parts and the route."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import shapely
from matplotlib.axes import Axes
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from sprayplan.coverage import CoveragePlan
from sprayplan.io import write_bytes_atomic


def _patch(ax: Axes, geom: BaseGeometry, **style: object) -> None:
    for poly in shapely.get_parts(geom):
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        rings = [poly.exterior, *poly.interiors]
        verts, codes = [], []
        for ring in rings:
            pts = list(ring.coords)
            verts += pts
            codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(pts) - 2) + [MplPath.CLOSEPOLY]
        ax.add_patch(PathPatch(MplPath(verts, codes), **style))


def plan_figure_png(plan: CoveragePlan) -> bytes:
    spec = plan.spec
    fig, ax = plt.subplots(figsize=(10, 8), dpi=110)
    _patch(ax, spec.field, facecolor="#f4f1e8", edgecolor="#6b5d3f", lw=1.2)
    for z in spec.no_spray_zones:
        _patch(
            ax,
            z.polygon.buffer(z.buffer_m),
            facecolor="#dbe9f7",
            edgecolor="#7aa7d6",
            lw=0.6,
            ls="--",
        )
        _patch(ax, z.polygon, facecolor="#9cc3ea", edgecolor="#3f79b5", lw=0.8)
    _patch(ax, plan.targets.free_space, facecolor="none", edgecolor="#b9b09a", lw=0.5, ls=":")
    for a in spec.obstacles:
        _patch(ax, a.polygon, facecolor="#555555", edgecolor="#222222", lw=0.8)
    for p in plan.pieces:
        _patch(ax, p.polygon, facecolor="#cde8c4", edgecolor="#4c8a3f", lw=0.6, alpha=0.9)
    for u in plan.unsprayable:
        _patch(ax, u.geometry, facecolor="#f2b8b5", edgecolor="#b3261e", lw=0.5, hatch="///")
    for leg in plan.route.legs:
        (x0, y0), (x1, y1) = leg.start_m, leg.end_m
        if leg.kind == "SPRAY":
            ax.plot([x0, x1], [y0, y1], color="#1b5e20", lw=1.6, solid_capstyle="round")
        else:
            ax.plot([x0, x1], [y0, y1], color="#7d7d7d", lw=0.8, ls="--")
    pts = spec.infected_points_m
    if len(pts) and len(pts) <= 20_000:
        ax.scatter(pts[:, 0], pts[:, 1], s=3, color="#c62828", zorder=5, linewidths=0)
    ax.plot(*spec.home_m, marker="^", color="#0d47a1", ms=9, zorder=6)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    spray_m, transit_m = plan.route.length_m("SPRAY"), plan.route.length_m("TRANSIT")
    ax.set_title(
        f"{spec.name}: {len(plan.pieces)} pieces, {plan.strip_count} strips, "
        f"spray {spray_m:.0f} m, transit {transit_m:.0f} m"
    )
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def write_plan_png(plan: CoveragePlan, path: Path) -> None:
    write_bytes_atomic(path, plan_figure_png(plan))
