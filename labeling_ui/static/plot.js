"use strict";
/* Small SVG charts for the dashboard: lines and points on linear axes, with reference lines and a legend. */
window.plots = (() => {
  const NS = "http://www.w3.org/2000/svg";
  const W = 440;
  const H = 290;
  const M = { left: 52, right: 14, top: 14, bottom: 58 };

  function node(tag, attrs, parent) {
    const n = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs)) n.setAttribute(k, String(v));
    if (parent) parent.append(n);
    return n;
  }

  function ticks(lo, hi, count = 5) {
    const raw = (hi - lo) / count;
    const mag = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
    const out = [];
    for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(Number(t.toPrecision(12)));
    return out;
  }

  function extent(values, fallback) {
    const finite = values.filter((v) => v !== null && v !== undefined && isFinite(v));
    if (!finite.length) return fallback;
    let lo = Math.min(...finite);
    let hi = Math.max(...finite);
    if (lo === hi) [lo, hi] = [lo - 0.5 * (Math.abs(lo) || 1), hi + 0.5 * (Math.abs(hi) || 1)];
    return [lo, hi];
  }

  /* Viridis-like colour for t in [0, 1], so that later iterations read as brighter. */
  function ramp(t) {
    const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
    const x = Math.min(1, Math.max(0, t)) * (stops.length - 1);
    const i = Math.min(stops.length - 2, Math.floor(x));
    const f = x - i;
    const c = stops[i].map((v, k) => Math.round(v + f * (stops[i + 1][k] - v)));
    return `rgb(${c.join(",")})`;
  }

  /*
   * spec: {x: {label, min?, max?}, y: {label, min?, max?}, series: [{name, color, points: [{x, y, color?, title?}],
   * kind: "line" | "dots" | "cross", dash?}], hlines/vlines: [{at, color, label}]}
   */
  function chart(container, spec) {
    const all = spec.series.flatMap((s) => s.points);
    const [ex0, ex1] = extent(all.map((p) => p.x).concat((spec.vlines || []).map((v) => v.at)), [0, 1]);
    const [ey0, ey1] = extent(all.map((p) => p.y).concat((spec.hlines || []).map((h) => h.at)), [0, 1]);
    const [x0, x1] = [spec.x.min ?? ex0, spec.x.max ?? ex1];
    const [y0, y1] = [spec.y.min ?? ey0, spec.y.max ?? ey1];
    const sx = (x) => M.left + ((x - x0) / (x1 - x0 || 1)) * (W - M.left - M.right);
    const sy = (y) => H - M.bottom - ((y - y0) / (y1 - y0 || 1)) * (H - M.top - M.bottom);

    const svg = node("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": spec.title || "" });
    for (const t of ticks(y0, y1)) {
      node("line", { x1: M.left, x2: W - M.right, y1: sy(t), y2: sy(t), class: "gridline" }, svg);
      node("text", { x: M.left - 6, y: sy(t) + 4, "text-anchor": "end" }, svg).textContent = t;
    }
    for (const t of ticks(x0, x1)) {
      node("line", { x1: sx(t), x2: sx(t), y1: H - M.bottom, y2: H - M.bottom + 4, class: "axis" }, svg);
      node("text", { x: sx(t), y: H - M.bottom + 16, "text-anchor": "middle" }, svg).textContent = t;
    }
    node("line", { x1: M.left, x2: W - M.right, y1: H - M.bottom, y2: H - M.bottom, class: "axis" }, svg);
    node("line", { x1: M.left, x2: M.left, y1: M.top, y2: H - M.bottom, class: "axis" }, svg);
    node("text", { x: (M.left + W - M.right) / 2, y: H - M.bottom + 32, "text-anchor": "middle" }, svg).textContent =
      spec.x.label;
    const ylabel = node("text", { x: 12, y: (M.top + H - M.bottom) / 2, "text-anchor": "middle" }, svg);
    ylabel.setAttribute("transform", `rotate(-90 12 ${(M.top + H - M.bottom) / 2})`);
    ylabel.textContent = spec.y.label;

    const reference = (h, horizontal) => {
      const at = horizontal ? sy(h.at) : sx(h.at);
      const line = horizontal
        ? { x1: M.left, x2: W - M.right, y1: at, y2: at }
        : { x1: at, x2: at, y1: M.top, y2: H - M.bottom };
      node("line", { ...line, stroke: h.color || "#c0392b", "stroke-dasharray": "5 4", "stroke-width": 1.2 }, svg);
      if (h.label) {
        const pos = horizontal ? { x: W - M.right - 4, y: at - 4, "text-anchor": "end" } : { x: at + 4, y: M.top + 10 };
        node("text", pos, svg).textContent = h.label;
      }
    };
    (spec.hlines || []).forEach((h) => reference(h, true));
    (spec.vlines || []).forEach((v) => reference(v, false));

    for (const s of spec.series) {
      const pts = s.points.filter((p) => isFinite(p.x) && isFinite(p.y) && p.y !== null);
      if (s.kind === "line" && pts.length) {
        const d = pts.map((p, i) => `${i ? "L" : "M"}${sx(p.x).toFixed(1)},${sy(p.y).toFixed(1)}`).join("");
        node("path", { d, fill: "none", stroke: s.color, "stroke-width": 2, "stroke-dasharray": s.dash || "" }, svg);
      }
      for (const p of pts) {
        const [cx, cy] = [sx(p.x), sy(p.y)];
        const mark =
          s.kind === "cross"
            ? node("path", { d: `M${cx - 4},${cy - 4}L${cx + 4},${cy + 4}M${cx - 4},${cy + 4}L${cx + 4},${cy - 4}`,
                stroke: p.color || s.color, "stroke-width": 1.5 }, svg)
            : node("circle", { cx, cy, r: s.kind === "line" ? 2.5 : 4.5, fill: p.color || s.color }, svg);
        if (p.title) node("title", {}, mark).textContent = p.title;
      }
    }

    // The legend runs under the axis, where it never hides a point.
    let lx = M.left;
    for (const s of spec.series.filter((x) => x.name)) {
      node("rect", { x: lx, y: H - 12, width: 12, height: 4, fill: s.color }, svg);
      node("text", { x: lx + 16, y: H - 7 }, svg).textContent = s.name;
      lx += 28 + 6.5 * s.name.length;
    }
    container.replaceChildren(svg);
  }

  return { chart, ramp };
})();
