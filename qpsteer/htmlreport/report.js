// qpsteer report: draws the sections of report.html from the JSON in #report-data (plotly.js).
"use strict";
const DATA = JSON.parse(document.getElementById("report-data").textContent);
const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39"];
const DASHES = ["solid", "dash", "dot", "dashdot", "longdash", "longdashdot"];
const CONFIG = {responsive: true, displaylogo: false};
const FONT = {size: 13};

function lawStyle(i) {
  // colour and dash both vary, and later laws are drawn thinner, so no law hides another
  return {color: COLORS[i % COLORS.length], dash: DASHES[Math.floor(i / 4) % DASHES.length],
          width: Math.max(1.2, 3.0 - 0.15 * i)};
}

function limitLines(t, limit, axis, both) {
  const x = [t[0], t[t.length - 1]];
  const style = {color: "#b00020", width: 1.5, dash: "dash"};
  const out = [{x: x, y: [limit, limit], mode: "lines", line: style, name: `limit ${limit} rad/s`,
                xaxis: "x" + axis, yaxis: "y" + axis, hoverinfo: "skip", legendgroup: "limit",
                showlegend: true}];
  if (both) out.push({x: x, y: [-limit, -limit], mode: "lines", line: style, xaxis: "x" + axis,
                      yaxis: "y" + axis, hoverinfo: "skip", legendgroup: "limit", showlegend: false});
  return out;
}

function stackedLayout(title, labels) {
  const n = labels.length, gap = 0.05, h = (1 - gap * (n - 1)) / n;
  const layout = {title: {text: title, font: {size: 15}}, font: FONT, hovermode: "x unified",
                  margin: {l: 70, r: 20, t: 50, b: 50}, legend: {orientation: "v"}, height: 170 * n + 120};
  labels.forEach((label, k) => {
    const top = 1 - k * (h + gap);
    layout["yaxis" + (k + 1)] = {domain: [top - h, top], title: {text: label}, zeroline: false};
    layout["xaxis" + (k + 1)] = {anchor: "y" + (k + 1), matches: k ? "x" : undefined,
                                 showticklabels: k === n - 1, title: k === n - 1 ? {text: "t (s)"} : undefined};
  });
  return layout;
}

// ---- Runs -------------------------------------------------------------------------------
function drawOverlay(div, maneuver) {
  const runs = maneuver.runs.map(i => DATA.runs.runs[i]);
  const traces = [];
  runs.forEach((r, i) => {
    const st = lawStyle(i);
    const common = {mode: "lines", line: st, legendgroup: r.law, name: r.law};
    traces.push({...common, x: r.t, y: r.m, xaxis: "x1", yaxis: "y1", showlegend: true});
    traces.push({...common, x: r.t, y: r.max_rate, xaxis: "x2", yaxis: "y2", showlegend: false});
    traces.push({...common, x: r.t, y: r.h_norm, xaxis: "x3", yaxis: "y3", showlegend: false});
    traces.push({...common, x: r.t, y: r.torque_error, xaxis: "x4", yaxis: "y4", showlegend: false});
  });
  if (runs.length) traces.push(...limitLines(runs[0].t, maneuver.limit, 2, false));
  const layout = stackedLayout(`${maneuver.name}: every law`,
    ["m", "max |rate| (rad/s)", "|h| (N m s)", "|torque error| (N m)"]);
  Plotly.newPlot(div, traces, layout, CONFIG);
}

function runPlot(div, r, title) {
  // one run alone: every gimbal's rate with the limit, the momentum components, m, the torque error
  const traces = [];
  r.rates.forEach((rate, g) => traces.push({x: r.t, y: rate, mode: "lines", name: `gimbal ${g + 1}`,
    line: {color: COLORS[g % COLORS.length]}, xaxis: "x1", yaxis: "y1", legendgroup: "g" + g}));
  traces.push(...limitLines(r.t, r.limit, 1, true));
  ["h_x", "h_y", "h_z"].forEach((name, c) => traces.push({x: r.t, y: r.h[c], mode: "lines", name: name,
    line: {color: ["#444", "#2ca02c", "#9467bd"][c]}, xaxis: "x2", yaxis: "y2"}));
  traces.push({x: r.t, y: r.m, mode: "lines", name: "m", line: {color: "#000"}, xaxis: "x3", yaxis: "y3"});
  traces.push({x: r.t, y: r.torque_error, mode: "lines", name: "|torque error|", line: {color: "#d62728"},
               xaxis: "x4", yaxis: "y4"});
  Plotly.newPlot(div, traces, stackedLayout(title,
    ["gimbal rates (rad/s)", "h (N m s)", "m", "|torque error| (N m)"]), CONFIG);
}

function drawRun(i) {
  const r = DATA.runs.runs[i];
  const title = `${r.maneuver} / ${r.law}: ${r.status}`;
  document.getElementById("run-detail-title").textContent = title;
  document.getElementById("run-detail").hidden = false;
  runPlot(document.getElementById("run-detail-plot"), r, title);
}

function setupRuns() {
  if (!DATA.runs) return;
  DATA.runs.maneuvers.forEach((m, k) => drawOverlay(document.getElementById("overlay-" + k), m));
  document.querySelectorAll("table.runs tr.run").forEach(tr => {
    const open = () => {
      document.querySelectorAll("table.runs tr.selected").forEach(x => x.classList.remove("selected"));
      tr.classList.add("selected");
      drawRun(Number(tr.dataset.run));
      document.getElementById("run-detail").scrollIntoView({block: "nearest"});
    };
    tr.addEventListener("click", open);
    tr.addEventListener("keydown", e => { if (e.key === "Enter") open(); });
  });
}

// ---- Atlas ------------------------------------------------------------------------------
function setupAtlas() {
  const a = DATA.atlas;
  if (!a) return;
  const traces = a.traces.map(t => ({type: "scatter3d", mode: "markers", x: t.xyz[0], y: t.xyz[1], z: t.xyz[2],
    name: `${t.kind} (${t.count.toLocaleString("en")})`, marker: {size: 1.6, color: t.color, opacity: 0.6},
    hovertemplate: `${t.kind}<br>h = (%{x:.3f}, %{y:.3f}, %{z:.3f}) N m s<extra></extra>`,
    visible: t.kind === "external" ? "legendonly" : true}));
  const marker = (p, name, symbol, color) => ({type: "scatter3d", mode: "markers+text", x: [p[0]], y: [p[1]],
    z: [p[2]], name: name, text: [name], textposition: "top center",
    marker: {size: 7, symbol: symbol, color: color, line: {color: "#000", width: 1}}});
  if (a.start) traces.push(marker(a.start, "start state", "diamond", "#ffd700"));
  if (a.locked) traces.push(marker(a.locked, a.locked_text, "cross", "#ff00ff"));
  const r = a.reach, axis = label => ({title: {text: label}, range: [-r, r]});
  Plotly.newPlot("atlas-3d", traces, {title: {text: `Singular surfaces: ${a.title}`, font: {size: 15}},
    font: FONT, height: 640, margin: {l: 0, r: 0, t: 50, b: 0},
    scene: {xaxis: axis("h_x (N m s)"), yaxis: axis("h_y (N m s)"), zaxis: axis("h_z (N m s)"),
            aspectmode: "cube"}, legend: {itemsizing: "constant"}}, CONFIG);
  const sel = document.getElementById("cut-axis"), off = document.getElementById("cut-offset");
  const width = document.getElementById("cut-width"), shown = document.getElementById("cut-offset-value");
  const step = Number((r / 100).toPrecision(2));  // 0 lies on the slider's grid
  off.step = step; off.min = -100 * step; off.max = 100 * step; off.value = 0;
  const drawCut = () => {
    const ax = Number(sel.value), w = Number(width.value);
    const c = Math.abs(Number(off.value)) < 1e-9 ? 0 : Number(off.value);
    shown.textContent = c.toFixed(3);
    const other = [0, 1, 2].filter(k => k !== ax), names = ["h_x", "h_y", "h_z"];
    const cut = a.traces.map(t => {
      const x = [], y = [];
      for (let i = 0; i < t.xyz[ax].length; i++) {
        if (Math.abs(t.xyz[ax][i] - c) < w) { x.push(t.xyz[other[0]][i]); y.push(t.xyz[other[1]][i]); }
      }
      return {type: "scattergl", mode: "markers", x: x, y: y, name: `${t.kind} (${x.length} in slab)`,
              marker: {size: 3, color: t.color}};
    });
    Plotly.react("atlas-cut", cut, {title: {text: `Cut: ${names[ax]} = ${c.toFixed(3)} ± ${w} N m s`,
      font: {size: 15}}, font: FONT, height: 560,
      xaxis: {title: {text: names[other[0]] + " (N m s)"}, range: [-r, r], constrain: "domain"},
      yaxis: {title: {text: names[other[1]] + " (N m s)"}, range: [-r, r], scaleanchor: "x",
              constrain: "domain"}}, CONFIG);
  };
  [sel, off, width].forEach(el => el.addEventListener("input", drawCut));
  drawCut();
}

// ---- Sweeps -----------------------------------------------------------------------------
function mapTrace(s, m, k, n) {
  // s: the section (the points' places and directions, shared by the maps); m: one law's map
  const axis = k + 1;
  return {type: "scattergl", mode: "markers", x: s.x, y: s.y, name: m.group,
    xaxis: "x" + axis, yaxis: "y" + axis,
    customdata: s.x.map((_, i) => [s.dir[0][i], s.dir[1][i], s.dir[2][i], m.either[i], m.sing[i], m.rate[i]]),
    text: m.stop,
    hovertemplate: "direction (%{customdata[0]:.3f}, %{customdata[1]:.3f}, %{customdata[2]:.3f})" +
      "<br>reach before either stop %{customdata[3]:.3f}<br>before singular %{customdata[4]:.3f}" +
      "<br>before the rate limit %{customdata[5]:.3f}<br>stop: %{text}<extra>" + m.group + "</extra>",
    marker: {size: n > 1 ? 5 : 8, color: m.either, cmin: 0, cmax: 1, colorscale: "Viridis",
             showscale: k === 0, colorbar: {title: {text: "reach"}, len: 0.8}}};
}

function outline(axis) {
  // the map's boundary: an ellipse 2 sqrt 2 by sqrt 2
  const x = [], y = [];
  for (let i = 0; i <= 120; i++) {
    const a = 2 * Math.PI * i / 120;
    x.push(2 * Math.SQRT2 * Math.cos(a)); y.push(Math.SQRT2 * Math.sin(a));
  }
  return {x: x, y: y, mode: "lines", line: {color: "#555", width: 1}, hoverinfo: "skip", showlegend: false,
          xaxis: "x" + axis, yaxis: "y" + axis};
}

function drawMaps() {
  const s = DATA.sweeps, all = document.getElementById("map-all").checked;
  const chosen = all ? s.maps.map((_, i) => i) : [Number(document.getElementById("map-law").value)];
  const cols = Math.min(2, chosen.length), rows = Math.ceil(chosen.length / cols);
  const traces = [], layout = {font: FONT, showlegend: false, margin: {l: 20, r: 20, t: 50, b: 20},
    height: Math.max(520, 420 * rows), annotations: [], clickmode: "event",
    title: {text: "Reach before either stop over the torque directions (equal-area map, lon 0 at +X)",
            font: {size: 15}}};
  chosen.forEach((g, k) => {
    const m = s.maps[g], axis = k + 1, c = k % cols, r = Math.floor(k / cols);
    traces.push(outline(axis), mapTrace(s, m, k, chosen.length));
    const marks = s.marks;
    traces.push({x: marks.map(p => p.x), y: marks.map(p => p.y), mode: "markers+text", text: marks.map(p => p.name),
      textposition: "top right", textfont: {color: "#000", size: 12},
      marker: {symbol: "star", size: 13, color: "#fff", line: {color: "#000", width: 1.5}},
      hoverinfo: "text", xaxis: "x" + axis, yaxis: "y" + axis, showlegend: false});
    const w = 1 / cols, h = 1 / rows;
    layout["xaxis" + axis] = {domain: [c * w + 0.01, (c + 1) * w - 0.01], visible: false, range: [-2.9, 2.9]};
    layout["yaxis" + axis] = {domain: [1 - (r + 1) * h + 0.02, 1 - r * h - 0.06], visible: false,
                              range: [-1.5, 1.5], scaleanchor: "x" + axis};
    layout.annotations.push({text: `<b>${m.group}</b>`, xref: "x" + axis + " domain", yref: "y" + axis + " domain",
                             x: 0.5, y: 1.04, showarrow: false, font: {size: 14}});
  });
  const div = document.getElementById("sweep-map");
  Plotly.newPlot(div, traces, layout, CONFIG).then(() => {
    div.removeAllListeners && div.removeAllListeners("plotly_click");
    div.on("plotly_click", ev => {
      const p = ev.points.find(q => q.data.type === "scattergl");
      if (!p) return;
      const g = chosen[Math.floor(p.curveNumber / 3)];
      showCase(s.maps[g], p.pointIndex % s.directions);
    });
  });
}

function showCase(m, d) {
  // m.cases: a column per field, an entry per direction (null where it has no case)
  const s = DATA.sweeps, cases = m.cases;
  const box = document.getElementById("sweep-case");
  box.hidden = false;
  const plot = document.getElementById("sweep-case-plot");
  if (cases.id[d] == null) {
    document.getElementById("sweep-case-title").textContent = `${m.group}: no case`;
    return;
  }
  const c = Object.fromEntries(Object.keys(cases).map(name => [name, cases[name][d]]));
  document.getElementById("sweep-case-title").textContent = `case ${c.id}`;
  const info = document.getElementById("sweep-case-info");
  info.innerHTML = "";
  const p = document.createElement("p");
  p.textContent = `direction (${s.dir[0][d]}, ${s.dir[1][d]}, ${s.dir[2][d]}); reach before either stop ` +
    `${c.either}; stop: ${c.stop}; min m ${c.min_m}; max rate ${c.max_rate} rad/s ` +
    `(limit ${s.limit}); integrated torque error ${c.torque_error} N m s.`;
  info.appendChild(p);
  const hist = s.histories[c.id];
  if (!hist) {
    Plotly.purge(plot);
    plot.hidden = true;
    const q = document.createElement("p");
    q.innerHTML = "Not recorded in this report; re-run it with ";
    const code = document.createElement("code");
    code.className = "command";
    code.textContent = s.command + c.id;
    q.appendChild(code);
    info.appendChild(q);
    return;
  }
  plot.hidden = false;
  runPlot(plot, hist, `case ${c.id} (recorded)`);
}

function setupSweeps() {
  if (!DATA.sweeps) return;
  document.getElementById("map-law").addEventListener("change", drawMaps);
  document.getElementById("map-all").addEventListener("change", drawMaps);
  drawMaps();
}

setupRuns();
setupAtlas();
setupSweeps();
document.body.dataset.ready = "true";
