// uPlot charts from a result's `charts` specs and `series` columns (app/sequences/base.py).
// Columns are decimated to MAX_POINTS so a long run cannot swamp the page.

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { el } from "./dom.js";

const MAX_POINTS = 4000;
const COLOURS = ["#1f5fa8", "#c2571a", "#2e7d32", "#8e3b9c", "#b8860b", "#00838f", "#6d4c41", "#c62828"];

function decimate(cols) {
  const n = cols[0].length;
  if (n <= MAX_POINTS) return cols;
  const stride = Math.ceil(n / MAX_POINTS);
  return cols.map((c) => c.filter((_, i) => i % stride === 0));
}

function isSorted(xs) {
  let last = -Infinity;
  for (const x of xs) {
    if (x == null) continue;
    if (x < last) return false;
    last = x;
  }
  return true;
}

function extent(values) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) if (v != null && Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  return lo <= hi ? [lo, hi] : [0, 1];
}

function padded([lo, hi]) {
  const pad = (hi - lo) * 0.05 || Math.abs(hi) * 0.05 || 1;
  return [lo - pad, hi + pad];
}

const axisFont = '12px system-ui, sans-serif';

/** Tick labels with as many decimals as the tick spacing needs; exponent form for tiny spacings. */
export function tickFormatter(_u, splits) {
  if (splits.length < 2) return splits.map((v) => String(v));
  const step = Math.abs(splits[1] - splits[0]) || Math.abs(splits[0]) || 1;
  const decimals = Math.max(0, -Math.floor(Math.log10(step)));
  if (decimals > 3) {
    // One exponent for the whole axis (that of its largest tick), as many digits as the step needs.
    const biggest = Math.max(...splits.map(Math.abs));
    const exp = Math.floor(Math.log10(biggest || step));
    const digits = Math.max(0, exp - Math.floor(Math.log10(step)));
    return splits.map((v) => (Math.abs(v) < step / 2 ? "0" : `${(v / 10 ** exp).toFixed(digits)}e${exp}`));
  }
  return splits.map((v) => (Math.abs(v) < step / 2 ? 0 : v).toFixed(decimals));
}

export function drawChart(container, spec, series) {
  const x = series[spec.x] ?? [];
  let ys = spec.y.map((name) => series[name] ?? []);
  if (spec.y_scale === "log") ys = ys.map((c) => c.map((v) => (v != null && v > 0 ? v : null)));
  const labels = spec.y_labels ?? spec.y;
  const scatter = spec.kind === "scatter" || !isSorted(x);
  const [xs, ...cols] = decimate([x, ...ys]);

  const figure = el("figure", { class: "chart" }, el("figcaption", {}, spec.title));
  const plotBox = el("div", { class: "chart-plot", role: "img", "aria-label": `${spec.title}: ${spec.y_label} against ${spec.x_label}` });
  figure.append(plotBox);
  container.append(figure);

  const width = Math.max(280, plotBox.clientWidth || container.clientWidth || 480);
  const xRange = padded(extent(xs));
  const yRange = padded(extent(cols.flat()));
  // Equal axes (x-y position plots): one inch is as long across as up, whatever the plot's shape.
  const dataX = xRange, dataY = yRange;
  const equal = (u, axis) => {
    const w = u.bbox?.width || 1, h = u.bbox?.height || 1;
    const perPx = Math.max((dataX[1] - dataX[0]) / w, (dataY[1] - dataY[0]) / h);
    const [lo, hi] = axis === "x" ? dataX : dataY;
    const half = (perPx * (axis === "x" ? w : h)) / 2;
    return [(lo + hi) / 2 - half, (lo + hi) / 2 + half];
  };
  const opts = {
    width,
    height: spec.equal_axes ? Math.min(width, 360) : 260,
    legend: { show: true },
    cursor: { drag: { x: true, y: false } },
    scales: {
      x: { time: false, range: spec.equal_axes ? (u) => equal(u, "x") : () => xRange },
      y: spec.y_scale === "log" ? { distr: 3 } : { range: spec.equal_axes ? (u) => equal(u, "y") : () => yRange },
    },
    axes: [
      { label: spec.x_label, font: axisFont, labelFont: axisFont, stroke: "#39424e", grid: { stroke: "#e3e6ea" },
        values: tickFormatter },
      { label: spec.y_label, font: axisFont, labelFont: axisFont, stroke: "#39424e", grid: { stroke: "#e3e6ea" },
        size: 78, values: spec.y_scale === "log" ? undefined : tickFormatter },
    ],
    series: [{ label: spec.x_label }],
  };
  let data;
  if (scatter) {
    // Points only, x unsorted allowed: uPlot's facet mode (mode 2) takes [x, y] per series.
    opts.mode = 2;
    opts.cursor = { show: false };
    opts.legend = { show: true, live: false };
    opts.series = [{}];
    data = [null];
    cols.forEach((c, i) => {
      const px = [], py = [];
      for (let k = 0; k < c.length; k++) if (c[k] != null && xs[k] != null) { px.push(xs[k]); py.push(c[k]); }
      data.push([px, py]);
      const colour = COLOURS[i % COLOURS.length];
      opts.series.push({ label: labels[i], stroke: colour, fill: colour,
        facets: [{ scale: "x", auto: false }, { scale: "y", auto: false }], paths: pointsPath(colour), points: { show: false } });
    });
  } else {
    cols.forEach((_, i) => opts.series.push({ label: labels[i], stroke: COLOURS[i % COLOURS.length], width: 1.5,
      points: { show: xs.length < 60 }, spanGaps: false }));
    data = [xs, ...cols];
  }
  const plot = new uPlot(opts, data, plotBox);
  const ro = new ResizeObserver(() => {
    const w = Math.max(280, plotBox.clientWidth);
    if (Math.abs(w - plot.width) > 4) plot.setSize({ width: w, height: spec.equal_axes ? Math.min(w, 360) : 260 });
  });
  ro.observe(plotBox);
  return { plot, dispose: () => { ro.disconnect(); plot.destroy(); } };
}

// Draw facet-mode points as small squares (uPlot's core ships no scatter path builder).
const pointsPath = (colour) => (u, seriesIdx) => {
  const [px, py] = u.data[seriesIdx];
  const size = 3 * devicePixelRatio;
  const xs = u.scales.x, ys = u.scales.y;
  const p = new Path2D();
  for (let i = 0; i < px.length; i++) {
    if (px[i] < xs.min || px[i] > xs.max || py[i] < ys.min || py[i] > ys.max) continue;
    const cx = u.valToPos(px[i], "x", true), cy = u.valToPos(py[i], "y", true);
    p.rect(cx - size / 2, cy - size / 2, size, size);
  }
  u.ctx.fillStyle = colour;
  u.ctx.fill(p);
  return null;
};
