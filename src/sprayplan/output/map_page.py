"""map.html: a plan or a flight on one self-contained web page (Leaflet), offline.

Operators look at a plan on a map before they fly it, often on a laptop at the field edge
with no network. So the page carries everything it needs: Leaflet 1.9.3 itself (vendored
in ``sprayplan/output/leaflet``, BSD-2-Clause, its images as data URIs), the layers as
GeoJSON (WGS84), and a few lines of script that draw them. Nothing is fetched unless the
operator asks for a basemap (``tiles_url``, e.g. a satellite layer when online).

Each :class:`MapLayer` is one entry of the layer control, which is also the legend (a
swatch of its style, its feature count). A line layer may be coloured by its features'
``speed_m_s`` (blue slow, red fast, a legend box giving the range) or by their
``sortie``; a feature whose ``spray`` is false is drawn dashed. Tooltips list the
layer's ``tooltip`` properties (leg, strip, piece, speed, dose...). A scale bar is always
shown. Canvas rendering keeps a plan of thousands of trajectory pieces responsive.

For tests and tools the page sets ``window.sprayplanMap = {counts: {layer: features}}``
once drawn.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

#: Colours of sorties 1, 2, ... (then again).
SORTIE_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d")


@dataclass(frozen=True, slots=True)
class MapLayer:
    """One toggleable layer: GeoJSON features (WGS84) and how to draw them."""

    name: str
    features: list[dict[str, Any]]
    style: dict[str, Any]  # Leaflet path options (color, weight, fillOpacity, dashArray...)
    tooltip: tuple[str, ...] = ()  # the properties a tooltip lists, in order
    shown: bool = True  # on when the page opens
    by_speed: bool = False  # lines coloured by ``speed_m_s``
    by_sortie: bool = False  # lines coloured by ``sortie``
    fit: bool = False  # the page opens zoomed to these
    legend: str = ""  # what the legend says beside the layer's swatch


def _leaflet(name: str) -> bytes:
    return resources.files("sprayplan.output").joinpath("leaflet", name).read_bytes()


def _leaflet_css() -> str:
    """Leaflet's stylesheet with its images inlined (no file beside the page)."""
    css = _leaflet("leaflet.css").decode()
    for image in ("layers.png", "layers-2x.png", "marker-icon.png"):
        uri = "data:image/png;base64," + base64.b64encode(_leaflet(image)).decode()
        css = css.replace(f"url(images/{image})", f"url({uri})")
    return css


def _script_json(value: Any) -> str:
    """JSON safe inside a <script> element."""
    text = json.dumps(value, separators=(",", ":"), allow_nan=False)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


_PAGE_CSS = """
html, body, #map { height: 100%; margin: 0; background: #f4f1ea; }
.sp-box { background: rgba(255,255,255,0.92); padding: 6px 9px; border-radius: 4px;
  box-shadow: 0 1px 4px rgba(0,0,0,0.3); font: 12px/1.4 sans-serif; color: #222; }
.sp-title b { font-size: 14px; }
.sp-legend div { display: flex; align-items: center; gap: 6px; margin: 2px 0; }
.sp-swatch { display: inline-block; width: 14px; height: 9px; border: 2px solid;
  vertical-align: middle; opacity: 0.8; }
.sp-note { color: #666; }
.leaflet-control-layers { font: 12px/1.3 sans-serif; max-height: 80vh; overflow-y: auto; }
.sp-ramp { display: inline-block; width: 80px; height: 8px;
  background: linear-gradient(to right, hsl(240,85%,45%), hsl(120,85%,45%), hsl(0,85%,45%)); }
.leaflet-tooltip table { border-collapse: collapse; }
.leaflet-tooltip th { text-align: left; padding-right: 6px; font-weight: normal; color: #555; }
.sp-with-below #map { height: 62vh; }
.sp-below { font: 12px/1.4 sans-serif; color: #222; padding: 8px 14px; background: #fff; }
.sp-below h1 { font-size: 16px; margin: 4px 0; }
.sp-below table { border-collapse: collapse; margin-top: 6px; }
.sp-below th, .sp-below td { border: 1px solid #bbb; padding: 2px 6px; text-align: left; }
.sp-below td.n { text-align: right; }
@media print {
  .leaflet-control-layers, .leaflet-control-zoom { display: none; }
  .sp-with-below #map { height: 120mm; }
  .sp-below { font-size: 9pt; padding: 0; }
  @page { size: A4 portrait; margin: 12mm; }
}
"""

_PAGE_JS = r"""
(function () {
  const data = JSON.parse(document.getElementById("sprayplan-data").textContent);
  const map = L.map("map", {preferCanvas: true, zoomSnap: 0.25, maxZoom: 24});
  if (data.tiles) {
    L.tileLayer(data.tiles, {maxZoom: 24, maxNativeZoom: 19, attribution: data.attribution})
      .addTo(map);
  }
  const esc = (s) => String(s).replace(/[&<>"]/g,
    (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
  const ramp = (v, lo, hi) => {
    const u = hi > lo ? Math.min(1, Math.max(0, (v - lo) / (hi - lo))) : 0;
    return "hsl(" + Math.round(240 * (1 - u)) + ",85%,45%)";
  };
  const overlays = {}, counts = {};
  let bounds = null;
  const legend = [];  // what the layer control's swatches cannot say (colour scales)
  for (const layer of data.layers) {
    const speeds = layer.features.map((f) => f.properties.speed_m_s)
      .filter((v) => typeof v === "number");
    const lo = speeds.length ? Math.min(...speeds) : 0;
    const hi = speeds.length ? Math.max(...speeds) : 0;
    const style = (f) => {
      const s = Object.assign({}, layer.style), p = f.properties;
      if (layer.by_speed && typeof p.speed_m_s === "number") s.color = ramp(p.speed_m_s, lo, hi);
      if (layer.by_sortie && p.sortie) {
        s.color = data.sortie_colours[(p.sortie - 1) % data.sortie_colours.length];
      }
      if (p.spray === false) {
        s.dashArray = "3 5"; s.weight = Math.max(1, (s.weight || 3) - 1.5); s.opacity = 0.7;
      }
      return s;
    };
    const group = L.geoJSON({type: "FeatureCollection", features: layer.features}, {
      style: style,
      pointToLayer: (f, at) => L.circleMarker(at, Object.assign({radius: 7}, style(f))),
      onEachFeature: (f, drawn) => {
        const rows = layer.tooltip.filter((k) => f.properties[k] !== undefined &&
          f.properties[k] !== null)
          .map((k) => "<tr><th>" + esc(k) + "</th><td>" + esc(f.properties[k]) + "</td></tr>")
          .join("");
        drawn.bindTooltip("<b>" + esc(layer.name) + "</b>" + (rows ? "<table>" + rows +
          "</table>" : ""), {sticky: true});
      },
    });
    counts[layer.name] = group.getLayers().length;
    if (layer.shown) group.addTo(map);
    if (layer.fit && counts[layer.name]) {
      bounds = bounds ? bounds.extend(group.getBounds()) : group.getBounds();
    }
    const st = layer.style, fill = st.fill === false ? "transparent" :
      esc(st.fillColor || st.color || "#333");
    let swatch = '<span class="sp-swatch" style="border-color:' + esc(st.color || "#333") +
      ";background:" + fill + '"></span>';
    if (layer.by_speed && speeds.length) {
      swatch = '<span class="sp-ramp"></span>';
      legend.push("<div>" + swatch + "<span>" + esc(layer.name) + ": " + lo.toFixed(1) +
        " to " + hi.toFixed(1) + " m/s; dashed: spray off</span></div>");
    }
    if (layer.by_sortie) {
      const seen = [...new Set(layer.features.map((f) => f.properties.sortie))].sort();
      swatch = seen.map((n) => '<span class="sp-swatch" style="border-color:' +
        data.sortie_colours[(n - 1) % data.sortie_colours.length] + '"></span>').join("");
      legend.push("<div><span>" + esc(layer.name) + ":</span>" + seen.map((n) =>
        '<span class="sp-swatch" style="border-color:' +
        data.sortie_colours[(n - 1) % data.sortie_colours.length] + '"></span>' + n)
        .join(" ") + "</div>");
    }
    const note = layer.legend ? ' <span class="sp-note">' + esc(layer.legend) + "</span>" : "";
    overlays[swatch + " " + esc(layer.name) + " (" + counts[layer.name] + ")" + note] = group;
  }
  const title = L.control({position: "topleft"});
  title.onAdd = () => {
    const div = L.DomUtil.create("div", "sp-box sp-title");
    div.innerHTML = "<b>" + esc(data.title) + "</b><br>" + esc(data.subtitle);
    return div;
  };
  title.addTo(map);
  L.control.layers(null, overlays, {collapsed: false, position: "topright"}).addTo(map);
  L.control.scale({metric: true, imperial: false, maxWidth: 200}).addTo(map);
  const key = L.control({position: "bottomright"});
  key.onAdd = () => {
    const div = L.DomUtil.create("div", "sp-box sp-legend");
    div.innerHTML = legend.join("");
    return div;
  };
  if (legend.length) key.addTo(map);
  if (bounds) map.fitBounds(bounds, {padding: [30, 30]}); else map.setView([0, 0], 2);
  window.sprayplanMap = {counts: counts};
})();
"""


def map_html(
    title: str,
    subtitle: str,
    layers: Sequence[MapLayer],
    tiles_url: str | None = None,
    attribution: str = "",
    below_html: str = "",
) -> str:
    """The page (see the module docstring); ``below_html`` (escaped by the caller) goes
    under a shorter map, as on a printed record."""
    data = {
        "title": title,
        "subtitle": subtitle,
        "tiles": tiles_url,
        "attribution": attribution,
        "sortie_colours": SORTIE_COLOURS,
        "layers": [
            {
                "name": layer.name,
                "features": layer.features,
                "style": layer.style,
                "tooltip": list(layer.tooltip),
                "shown": layer.shown,
                "by_speed": layer.by_speed,
                "by_sortie": layer.by_sortie,
                "fit": layer.fit,
                "legend": layer.legend,
            }
            for layer in layers
        ],
    }
    body = ' class="sp-with-below"' if below_html else ""
    below = f'<section class="sp-below">{below_html}</section>\n' if below_html else ""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n"
        f"<style>{_leaflet_css()}</style>\n<style>{_PAGE_CSS}</style>\n"
        f"<script>{_leaflet('leaflet.js').decode()}</script>\n"
        f'</head>\n<body{body}>\n<div id="map"></div>\n{below}'
        f'<script type="application/json" id="sprayplan-data">{_script_json(data)}</script>\n'
        f"<script>{_PAGE_JS}</script>\n</body>\n</html>\n"
    )
