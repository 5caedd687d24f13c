// The PRISM campaign dashboard: plain ES module, no build step, no third-party code.
// The API key is asked for once and kept in sessionStorage (this tab only); every data request
// sends it as a Bearer token, so a page without a key shows nothing but the key form.

import { trainingView } from "./curves.js";

const KEY = "prism-key";
const POLL_MS = Number(new URLSearchParams(location.search).get("poll") || 2000);
const view = document.getElementById("view");
let timer = null;  // the current page's poll
let scopes = [];

// ---- small helpers ------------------------------------------------------------------------

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined && v !== false) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

const SVG = "http://www.w3.org/2000/svg";
function svg(tag, attrs = {}, ...children) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  for (const c of children.flat()) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function fmt(v) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(3);
  if (Array.isArray(v)) return v.map(fmt).join(" – ");
  return String(v);
}

class ApiError extends Error {
  constructor(status, detail) { super(detail); this.status = status; }
}

async function api(path, options = {}) {
  const key = sessionStorage.getItem(KEY);
  if (!key) throw new ApiError(401, "no API key");
  const r = await fetch(path, { ...options, headers: { ...(options.headers || {}), Authorization: `Bearer ${key}` } });
  if (r.status === 401) {  // a key the server does not know: ask again
    sessionStorage.removeItem(KEY);
    const body = await r.json().catch(() => ({}));
    showLogin(body.detail || "unknown API key");
    throw new ApiError(401, body.detail || "unknown API key");
  }
  return r;
}

async function json(path, options) {
  const r = await api(path, options);
  const body = await r.json().catch(() => ({}));
  if (!r.ok) throw new ApiError(r.status, typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail));
  return body;
}

function stopPolling() { if (timer) { clearTimeout(timer); timer = null; } }

function poll(fn) {
  stopPolling();
  const tick = async () => {
    try { await fn(); } catch (e) { if (e.status === 401) return; console.error(e); }
    timer = setTimeout(tick, POLL_MS);
  };
  tick();
}

// ---- key entry ----------------------------------------------------------------------------

function showLogin(message = "") {
  stopPolling();
  document.getElementById("who").textContent = "";
  document.getElementById("logout").hidden = true;
  const input = el("input", { id: "key", type: "password", autocomplete: "off", placeholder: "API key", required: true });
  const form = el("form", { class: "login card", id: "login" },
    el("h1", {}, "API key"),
    el("p", { class: "muted" }, "The key is kept in this browser tab only (session storage)."),
    input, el("button", { type: "submit", id: "login-button" }, "Open the dashboard"),
    el("p", { class: "error", id: "login-error" }, message));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    sessionStorage.setItem(KEY, input.value.trim());
    try { await loadScopes(); route(); } catch (e) { if (e.status !== 401) showLogin(e.message); }
  });
  view.replaceChildren(form);
  input.focus();
}

async function loadScopes() {
  scopes = (await json("/v1/whoami")).scopes;
  document.getElementById("who").textContent = `key: ${scopes.join(", ")}`;
  document.getElementById("logout").hidden = false;
}

document.getElementById("logout").addEventListener("click", () => {
  sessionStorage.removeItem(KEY);
  showLogin();
});

// ---- campaigns list -----------------------------------------------------------------------

const rates = new Map();  // campaign id -> {labels, at}: labels/s from two successive polls

function labelRate(id, labels) {
  const now = performance.now();
  const prev = rates.get(id);
  rates.set(id, { labels, at: now, rate: prev && now > prev.at ? (labels - prev.labels) / ((now - prev.at) / 1000) : null });
  return rates.get(id).rate;
}

// a finished campaign's rate is its mean over its life (two polls of a finished one would say 0)
function rateText(d, rate) {
  if (d.status !== "active") {
    const seconds = (Date.parse(d.updated_at) - Date.parse(d.created_at)) / 1000;
    return seconds > 0 && d.labels ? `${(d.labels / seconds).toFixed(1)} (mean)` : "–";
  }
  return rate === null ? "–" : rate.toFixed(1);
}

// how long the chunks queued now take at the current rate (the planner queues more each iteration)
function etaText(d, rate) {
  const left = d.chunks.queued + d.chunks.started, done = d.chunks.finished;
  if (d.status !== "active") return "–";
  if (!left) return "no chunk queued (planning or training)";
  if (!rate || rate <= 0 || !done) return "– (no rate yet)";
  const seconds = (left * d.labels / done) / rate;
  return seconds < 90 ? `≈ ${seconds.toFixed(0)} s for the ${left} queued chunks` : `≈ ${(seconds / 60).toFixed(0)} min for the ${left} queued chunks`;
}

function chunks(c) { return `${c.queued} queued · ${c.started} running · ${c.finished} done · ${c.failed} failed`; }

async function showCampaigns() {
  const body = el("tbody");
  const workers = el("tbody");
  view.replaceChildren(el("h1", {}, "Campaigns"),
    el("table", { id: "campaigns" },
      el("thead", {}, el("tr", {}, ["id", "name", "scenario", "status", "iteration", "labels", "labels/s", "chunks", "error"].map((h) => el("th", {}, h)))),
      body),
    el("h2", {}, "Workers"),
    el("table", { id: "workers" },
      el("thead", {}, el("tr", {}, ["name", "state", "queues", "current job", "last heartbeat"].map((h) => el("th", {}, h)))),
      workers));
  poll(async () => {
    drawWorkers(workers, await json("/v1/workers"));
    const page = await json("/v1/campaigns?limit=50");
    const details = await Promise.all(page.items.map((c) => json(`/v1/campaigns/${c.id}`)));
    body.replaceChildren(...details.map((d) => {
      const rate = labelRate(d.id, d.labels);
      return el("tr", { class: "clickable", "data-id": d.id, onclick: () => { location.hash = `#/campaigns/${d.id}`; } },
        el("td", {}, d.id), el("td", {}, d.name), el("td", {}, d.scenario),
        el("td", { class: `status status-${d.status}` }, d.status), el("td", {}, d.current_iteration),
        el("td", {}, d.labels), el("td", { class: "rate" }, rateText(d, rate)),
        el("td", {}, chunks(d.chunks)), el("td", { class: "error" }, d.error || ""));
    }));
    if (!details.length) body.replaceChildren(el("tr", {}, el("td", { colspan: 9, class: "muted" }, "no campaigns yet")));
  });
}

function drawWorkers(body, list) {
  body.replaceChildren(...list.map((w) => el("tr", {},
    el("td", {}, w.name), el("td", { class: `status status-${w.state}` }, w.state), el("td", {}, w.queues.join(", ")),
    el("td", {}, w.current_job_id || "–"), el("td", {}, w.last_heartbeat ? new Date(w.last_heartbeat).toLocaleTimeString() : "–"))));
  if (!list.length) body.replaceChildren(el("tr", {}, el("td", { colspan: 5, class: "muted" }, "no live worker on this coordinator's queues")));
}

// failed chunks, and chunks put back after an error; the traceback only comes to a write key
function drawFailures(table, list) {
  table.replaceChildren(
    el("thead", {}, el("tr", {}, ["chunk", "iteration", "kind", "status", "attempts", "worker", "error"].map((h) => el("th", {}, h)))),
    el("tbody", {}, ...list.map((f) => el("tr", {},
      el("td", {}, f.chunk_id), el("td", {}, f.iteration), el("td", {}, f.kind), el("td", {}, f.status),
      el("td", {}, f.attempts), el("td", {}, f.worker || "–"),
      el("td", { class: "error" }, f.traceback
        ? el("details", {}, el("summary", {}, f.error), el("pre", {}, f.traceback))
        : f.error)))));
  if (!list.length) table.replaceChildren(el("tbody", {}, el("tr", {}, el("td", { class: "muted" }, "no failed chunks"))));
}

// ---- one campaign -------------------------------------------------------------------------

const TABLE_I = ["k", "n_labels", "n_new_labels", "unsafe_ratio", "safe_acc", "unsafe_acc", "auroc", "safe_acc_ci", "unsafe_acc_ci"];

async function showCampaign(id) {
  const facts = el("dl", { class: "facts", id: "facts" });
  const cancel = el("button", { id: "cancel" }, "Cancel campaign");
  const message = el("p", { id: "message", class: "error" });
  const table1 = el("table", { id: "table1" });
  const table1Notes = el("div", { id: "table1-notes" });
  const curve = el("div", { id: "refine-curve" });
  const training = el("div", { id: "training-curve" });
  const byPhase = el("div", { id: "by-phase" });
  const fig3 = el("div", { id: "fig3" });
  const fig4 = el("div", { id: "fig4" });
  const labels = el("table", { id: "labels" });
  const failures = el("table", { id: "failures" });
  const replay = el("div", { id: "replay-panel", class: "card" }, el("p", { class: "muted" }, "Click a label to watch its fallback rollout."));
  const canWrite = scopes.includes("write");
  cancel.disabled = !canWrite;
  if (!canWrite) cancel.title = "needs a key with the write scope";
  cancel.addEventListener("click", () => cancelCampaign(id));
  view.replaceChildren(
    el("p", {}, el("a", { href: "#/" }, "← all campaigns")),
    el("h1", { id: "title" }, `Campaign ${id}`),
    el("div", { class: "row" }, el("div", { class: "card" }, facts, el("p", {}, cancel), message)),
    el("h2", {}, "Table I: the monitor after each iteration"), table1, table1Notes,
    el("div", { class: "figs" },
      el("div", {}, el("h2", {}, "Refinement curve"), curve),
      el("div", {}, el("h2", {}, "Training curve of the latest monitor"), training),
      el("div", {}, el("h2", {}, "Labels by phase and reason"), byPhase),
      el("div", {}, el("h2", {}, "Spatial map of the test labels (Fig. 4)"), fig4)),
    el("h2", {}, "V̂ along the test trajectories, with the true labels (Fig. 3)"), fig3,
    el("h2", {}, "Failed chunks"), failures,
    el("h2", {}, "Labels (click to replay)"),
    el("div", { class: "labels-and-replay" }, el("div", {}, labels), replay));
  let seen = null;  // refresh the heavy parts only when the campaign moved on
  let nominalContacts = 0;  // labels left out of training (from the figures' counts)
  poll(async () => {
    const d = await json(`/v1/campaigns/${id}`);
    drawFailures(failures, await json(`/v1/campaigns/${id}/failures`));
    const rate = labelRate(d.id, d.labels);
    document.getElementById("title").textContent = `Campaign ${d.id}: ${d.name} (${d.scenario})`;
    facts.replaceChildren(
      el("dt", {}, "status"), el("dd", { id: "status", class: `status-${d.status}` }, d.status),
      el("dt", {}, "iteration"), el("dd", { id: "iteration" }, d.current_iteration),
      el("dt", {}, "labels"), el("dd", { id: "label-count" }, d.labels),
      el("dt", {}, "labels/s"), el("dd", { id: "rate" }, rateText(d, rate)),
      el("dt", {}, "ETA"), el("dd", { id: "eta" }, etaText(d, rate)),
      el("dt", {}, "chunks"), el("dd", {}, chunks(d.chunks)),
      ...(d.error ? [el("dt", {}, "error"), el("dd", { class: "error" }, d.error)] : []),
      ...(d.warnings.length ? [el("dt", {}, "warnings"), el("dd", {}, d.warnings.join("; "))] : []));
    if (d.status !== "active") cancel.disabled = true;
    drawTable1(table1, d.iterations);
    drawTable1Notes(table1Notes, d, nominalContacts);
    drawRefinement(curve, d.iterations);
    const state = `${d.status}/${d.iterations.length}/${d.current_iteration}`;
    if (state !== seen) {
      seen = state;
      const f = await json(`/v1/campaigns/${id}/figures`);
      nominalContacts = f.by_phase_reason.filter((c) => c.reason === "nominal_contact").reduce((a, c) => a + c.count, 0);
      drawTable1Notes(table1Notes, d, nominalContacts);
      drawByPhase(byPhase, f.by_phase_reason, phaseOrder(f));
      drawFig3(fig3, f);
      drawFig4(fig4, f);
      await drawTraining(training, id);
      await drawLabels(labels, id, replay);
    }
  });
}

async function cancelCampaign(id) {
  const message = document.getElementById("message");
  try {
    await json(`/v1/campaigns/${id}/cancel`, { method: "POST" });
    message.className = "muted";
    message.textContent = "cancelled";
  } catch (e) {
    message.className = "error";
    message.textContent = `cannot cancel: ${e.message}`;
  }
}
// for the browser tests: the cancel a read key's button would send, and the phase table's order
window.prism = {
  cancel: cancelCampaign, drawByPhase: (...a) => drawByPhase(...a), phaseOrder: (f) => phaseOrder(f),
  drawFailures: (...a) => drawFailures(...a),
};

const degenerate = (v) => Array.isArray(v) && v.length === 2 && v[0] === v[1];

function drawTable1(table, rows) {
  if (!rows.length) { table.replaceChildren(el("tr", {}, el("td", { class: "muted" }, "no iteration finished yet"))); return; }
  const cols = TABLE_I.filter((c) => rows.some((r) => c in r));
  const cell = (r, c) => degenerate(r[c])
    ? el("td", { class: "degenerate", title: "a zero-width interval: see the note below the table" }, `${fmt(r[c])} ⚠`)
    : el("td", {}, fmt(r[c]));
  table.replaceChildren(
    el("thead", {}, el("tr", {}, cols.map((c) => el("th", {}, c)))),
    el("tbody", {}, rows.map((r) => el("tr", { "data-k": r.k }, cols.map((c) => cell(r, c))))));
}

// what a newcomer would misread in Table I: labels left out of training, intervals of width zero
function drawTable1Notes(box, d, contacts) {
  const rows = d.iterations, notes = [];
  notes.push(el("p", { class: "muted", id: "labels-note" },
    "n_labels: the labels trained on; n_new_labels: the labels drawn in that iteration. ",
    contacts ? `${contacts} of the campaign's labels are nominal contacts (the state already touched the scene when the stop fired): they are left out of training and metrics, so n_labels can be smaller.`
      : "Labels the campaign leaves out of training (nominal contacts) would not count in n_labels."));
  const nTest = d.config.n_test;
  if (rows.some((r) => TABLE_I.some((c) => c.endsWith("_ci") && degenerate(r[c])))) {
    notes.push(el("p", { class: "warn", id: "ci-warning" },
      `⚠ Some intervals have zero width: the bootstrap resamples test trajectories, and with ${nTest} test trajector${nTest === 1 ? "y" : "ies"}` +
      " (or a metric equal on all of them) it cannot vary. The interval then says nothing about the uncertainty; give the campaign n_test ≥ 5."));
  }
  box.replaceChildren(...notes);
}

// phase bands: pale, and neither red nor blue, which mark the labels drawn on top of them
const PHASE_COLOURS = ["#ece3cf", "#d9ead3", "#e3e3e3", "#f3e9b8", "#d5e8e0", "#eadfd0", "#dde6c4"];
const phaseColour = (i) => PHASE_COLOURS[i % PHASE_COLOURS.length];

// a line chart: series [{name, colour, points: [[x, y]], dash?}], y in [0, yMax]; marks: dashed
// vertical lines [{x, y, label}] with a dot at (x, y)
function lineChart(series, { width = 560, height = 200, xLabel = "", yLabel = "", alpha = null, bands = [], ticks = [], yMax = 1, marks = [] } = {}) {
  const pad = { l: 42, r: 12, t: 10, b: 30 };
  const xs = series.flatMap((s) => s.points.map((p) => p[0])).concat(bands.flatMap((b) => [b.start, b.end]));
  const x0 = Math.min(...xs), x1 = Math.max(...xs) || 1;
  const X = (x) => pad.l + ((x - x0) / ((x1 - x0) || 1)) * (width - pad.l - pad.r);
  const Y = (y) => height - pad.b - (y / yMax) * (height - pad.t - pad.b);
  const g = svg("svg", { width, height, viewBox: `0 0 ${width} ${height}`, class: "chart" });
  const names = [...new Set(bands.map((b) => b.phase))];
  for (const b of bands) {
    g.append(svg("rect", { x: X(b.start), y: pad.t, width: Math.max(0, X(b.end) - X(b.start)), height: height - pad.t - pad.b, fill: phaseColour(names.indexOf(b.phase)), class: "phase-band" },
      svg("title", {}, b.phase)));
  }
  g.append(svg("line", { x1: pad.l, x2: width - pad.r, y1: Y(0), y2: Y(0), stroke: "#999" }));
  g.append(svg("line", { x1: pad.l, x2: pad.l, y1: Y(0), y2: Y(yMax), stroke: "#999" }));
  for (const y of [0, yMax / 2, yMax]) g.append(svg("text", { x: pad.l - 6, y: Y(y) + 4, "text-anchor": "end" }, +y.toPrecision(2)));
  g.append(svg("text", { x: X(x0), y: height - 8 }, fmt(x0)), svg("text", { x: X(x1), y: height - 8, "text-anchor": "end" }, fmt(x1)));
  g.append(svg("text", { x: (width + pad.l) / 2, y: height - 8, "text-anchor": "middle" }, xLabel));
  g.append(svg("text", { x: 4, y: pad.t + 8 }, yLabel));
  if (alpha !== null) g.append(svg("line", { x1: pad.l, x2: width - pad.r, y1: Y(alpha), y2: Y(alpha), stroke: "#777", "stroke-dasharray": "4 3" }));
  for (const s of series) {
    if (!s.points.length) continue;
    g.append(svg("polyline", { points: s.points.map((p) => `${X(p[0])},${Y(p[1])}`).join(" "), fill: "none", stroke: s.colour, "stroke-width": 1.5, ...(s.dash ? { "stroke-dasharray": s.dash } : {}) }));
    if (s.dots) for (const p of s.points) g.append(svg("circle", { cx: X(p[0]), cy: Y(p[1]), r: 3, fill: s.colour }));
  }
  for (const m of marks) {
    g.append(svg("line", { x1: X(m.x), x2: X(m.x), y1: Y(0), y2: Y(yMax), stroke: "#777", "stroke-dasharray": "2 3", class: "mark" }, svg("title", {}, m.label)));
    if (typeof m.y === "number") g.append(svg("circle", { cx: X(m.x), cy: Y(m.y), r: 3.5, fill: "none", stroke: "#222", class: "mark-dot" }, svg("title", {}, m.label)));
  }
  for (const t of ticks) {
    const y = t.safe ? Y(1.02) : Y(-0.02);
    g.append(svg("line", { x1: X(t.t), x2: X(t.t), y1: y - 4, y2: y + 4, stroke: t.safe ? "var(--safe)" : "var(--unsafe)" }, svg("title", {}, t.reason)));
  }
  const legend = el("div", { class: "muted legend" }, series.map((s) => el("span", { style: `color:${s.colour}` }, `${s.dash ? "- -" : "—"} ${s.name}`)),
    marks.length ? el("span", {}, "┆ best epoch (the weights kept)") : "");
  const phases = names.length ? el("div", { class: "muted legend phase-legend" },
    names.map((n, i) => el("span", {}, el("span", { class: "swatch", style: `background:${phaseColour(i)}` }), n)),
    ticks.length ? [el("span", { class: "safe" }, "| safe label"), el("span", { class: "unsafe" }, "| unsafe label")] : []) : "";
  return el("div", {}, g, legend, phases);
}

// train vs held-out loss per epoch of the latest monitor, early stopping's kept epoch marked
async function drawTraining(box, id) {
  let c;
  try { c = await json(`/v1/campaigns/${id}/monitor/curves`); } catch (e) {
    if (e.status !== 404) throw e;
    box.replaceChildren(el("p", { class: "muted" }, "no monitor trained yet"));
    return;
  }
  const v = trainingView(c);
  if (!v) { box.replaceChildren(el("p", { class: "muted" }, `the monitor of iteration ${c.iteration} was trained before per-epoch curves were recorded`)); return; }
  box.replaceChildren(lineChart(v.series, { xLabel: "epoch", yLabel: "loss", yMax: v.yMax, marks: v.marks }),
    el("p", { class: "muted", id: "training-summary" }, v.summary));
}

function drawRefinement(box, rows) {
  const metrics = [["safe_acc", "#2d6fbe"], ["unsafe_acc", "#c8372d"], ["auroc", "#333"]];
  const series = metrics.map(([m, colour]) => ({ name: m, colour, dots: true,
    points: rows.filter((r) => typeof r[m] === "number").map((r) => [r.n_labels ?? r.k, r[m]]) }));
  box.replaceChildren(rows.length ? lineChart(series, { xLabel: "labels trained on", yLabel: "metric" }) : "");
}

// the task's order of phases: as they come along the test trajectories (Approach, Pick, ...),
// never alphabetical; phases no test trajectory shows come after, as counted
function phaseOrder(f) {
  const seen = [];
  for (const c of f.curves) for (const b of c.phases) if (!seen.includes(b.phase)) seen.push(b.phase);
  return seen;
}

function drawByPhase(box, counts, order = []) {
  if (!counts.length) { box.replaceChildren(el("p", { class: "muted" }, "no labels yet")); return; }
  const counted = [...new Set(counts.map((c) => c.phase))];
  const phases = order.filter((p) => counted.includes(p)).concat(counted.filter((p) => !order.includes(p)));
  const reasons = [...new Set(counts.map((c) => c.reason))].sort();
  const n = (p, r) => counts.filter((c) => c.phase === p && c.reason === r).reduce((a, c) => a + c.count, 0);
  box.replaceChildren(el("table", { id: "by-phase-table" },
    el("thead", {}, el("tr", {}, el("th", {}, "phase"), reasons.map((r) => el("th", { class: r === "mrc_reached" ? "safe" : "unsafe" }, r)), el("th", {}, "unsafe share"))),
    el("tbody", {}, phases.map((p) => {
      const total = reasons.reduce((a, r) => a + n(p, r), 0);
      const unsafe = total - n(p, "mrc_reached") - n(p, "nominal_contact");
      return el("tr", {}, el("td", {}, p), reasons.map((r) => el("td", {}, n(p, r) || "")), el("td", {}, total ? `${((100 * unsafe) / total).toFixed(0)} %` : "–"));
    }))));
}

function drawFig3(box, f) {
  if (!f.curves.length) { box.replaceChildren(el("p", { class: "muted" }, "no test trajectory stored yet")); return; }
  box.replaceChildren(el("div", { class: "fig3-grid" }, f.curves.map((c) => el("div", { class: "fig3-curve" },
    el("p", { class: "muted" }, c.trajectory),
    lineChart([{ name: `V̂ (monitor of iteration ${f.monitor_iteration ?? "–"})`, colour: "#222", points: c.v_hat ? c.t.map((t, i) => [t, c.v_hat[i]]) : [] }],
      { width: 1100, height: 230, xLabel: "time (s)", yLabel: "V̂", alpha: f.alpha, bands: c.phases, ticks: c.labels })))));
}

// Fig. 4: P(safe) interpolated over the workspace (inverse-distance weighting of the labeled
// test states), the states themselves on top; where no label is near, the map stays pale
function drawFig4(box, f) {
  const m = f.map;
  if (!m.x.length) { box.replaceChildren(el("p", { class: "muted" }, "no labeled test state yet")); return; }
  const W = 420, H = 320, pad = 30;
  let [x0, x1] = [Math.min(...m.x), Math.max(...m.x)], [y0, y1] = [Math.min(...m.y), Math.max(...m.y)];
  const span = Math.max(x1 - x0, y1 - y0, 1e-3);
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  [x0, x1, y0, y1] = [cx - span * 0.55, cx + span * 0.55, cy - span * 0.55, cy + span * 0.55];
  const canvas = el("canvas", { width: W, height: H, id: "fig4-canvas" });
  const ctx = canvas.getContext("2d");
  const X = (x) => pad + ((x - x0) / (x1 - x0)) * (W - 2 * pad);
  const Y = (y) => H - pad - ((y - y0) / (y1 - y0)) * (H - 2 * pad);
  const cell = 6, reach = span * 0.08;
  for (let px = pad; px < W - pad; px += cell) {
    for (let py = pad; py < H - pad; py += cell) {
      const wx = x0 + ((px - pad) / (W - 2 * pad)) * (x1 - x0), wy = y0 + ((H - pad - py) / (H - 2 * pad)) * (y1 - y0);
      let num = 0, den = 0, near = Infinity;
      for (let i = 0; i < m.x.length; i++) {
        const d2 = (m.x[i] - wx) ** 2 + (m.y[i] - wy) ** 2;
        near = Math.min(near, d2);
        const w = 1 / (d2 + 1e-9) ** 1.5;
        num += w * (m.safe[i] ? 1 : 0); den += w;
      }
      const p = num / den, conf = Math.exp(-near / (reach * reach));
      const r = Math.round(200 * (1 - p) + 45 * p), b = Math.round(45 * (1 - p) + 190 * p);
      ctx.fillStyle = `rgba(${r}, 90, ${b}, ${(0.15 + 0.6 * conf).toFixed(3)})`;
      ctx.fillRect(px, py, cell, cell);
    }
  }
  for (let i = 0; i < m.x.length; i++) {
    ctx.fillStyle = m.safe[i] ? "#2d6fbe" : "#c8372d";
    ctx.beginPath(); ctx.arc(X(m.x[i]), Y(m.y[i]), 2.5, 0, 2 * Math.PI); ctx.fill();
  }
  ctx.fillStyle = "#555"; ctx.font = "11px system-ui";
  ctx.fillText(m.x_label, W / 2 - 20, H - 8); ctx.fillText(m.y_label, 4, 14);
  box.replaceChildren(canvas, el("p", { class: "muted" }, `${m.x.length} labeled test states; colour: interpolated share of safe labels (blue safe, red unsafe)`));
}

async function drawLabels(table, id, panel) {
  const unsafe = await json(`/v1/campaigns/${id}/labels?safe=false&limit=40`);
  const safe = await json(`/v1/campaigns/${id}/labels?safe=true&limit=10`);
  const items = unsafe.items.concat(safe.items);
  const cols = ["id", "trajectory", "state", "phase", "reason", "contact", "decision (s)", "iteration"];
  table.replaceChildren(
    el("thead", {}, el("tr", {}, cols.map((c) => el("th", {}, c)))),
    el("tbody", {}, items.length ? items.map((x) => el("tr", { class: "clickable label-row", "data-label": x.id, onclick: () => playReplay(id, x, panel) },
      el("td", {}, x.id), el("td", {}, x.trajectory_id), el("td", {}, x.state_index), el("td", {}, x.phase || "–"),
      el("td", { class: x.safe ? "safe" : "unsafe" }, x.reason), el("td", {}, (x.contact || []).join(" / ")),
      el("td", {}, x.decision_time.toFixed(3)), el("td", {}, x.iteration)))
      : el("tr", {}, el("td", { colspan: cols.length, class: "muted" }, "no labels yet"))));
}

let replayToken = 0;
async function playReplay(campaign, label, panel) {
  const token = ++replayToken;  // a later click wins
  const status = el("p", { id: "replay-status", class: "muted" }, "asking for the replay…");
  panel.replaceChildren(el("h2", {}, `Label ${label.id}: ${label.reason}`), status);
  panel.scrollIntoView({ block: "nearest" });  // sticky beside the list; on a narrow screen, below it
  const url = `/v1/campaigns/${campaign}/labels/${label.id}/replay`;
  for (;;) {
    const r = await api(url);
    if (token !== replayToken) return;
    if (r.status === 200) {
      const blob = await r.blob();
      const video = el("video", { id: "replay", controls: true, muted: true, autoplay: true, playsinline: true, width: 480 });
      video.src = URL.createObjectURL(blob);
      status.textContent = "rendered";
      panel.append(video);
      panel.scrollIntoView({ block: "nearest" });
      video.play().catch(() => {});  // autoplay may be refused; the controls stay
      return;
    }
    const body = await r.json().catch(() => ({}));
    if (r.status !== 202) {
      status.className = "error";
      status.textContent = body.detail || `error ${r.status}`;
      return;
    }
    status.textContent = `${body.status}…`;
    await new Promise((ok) => setTimeout(ok, 1000 * (body.retry_after || 2)));
  }
}

// ---- routing ------------------------------------------------------------------------------

async function route() {
  stopPolling();
  if (!sessionStorage.getItem(KEY)) { showLogin(); return; }
  if (!scopes.length) { try { await loadScopes(); } catch (e) { if (e.status !== 401) showLogin(e.message); return; } }
  const m = location.hash.match(/^#\/campaigns\/(\d+)/);
  if (m) showCampaign(Number(m[1])); else showCampaigns();
}

window.addEventListener("hashchange", route);
route();
