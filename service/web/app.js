// The page of `wfw serve`: the documented /v1/jobs routes for jobs and results, and two helpers
// of the page (/v1/web/parse, /v1/web/jobs/{id}/picture) that are left out of the API schema.
// The API key lives in the input field only: it is never stored, and sent only to this server.
"use strict";

const $ = (id) => document.getElementById(id);
const FINAL = new Set(["succeeded", "failed", "cancelled"]);
// Every second while a job is queued or running, else every five; longer when rate limited (429).
const POLL_ACTIVE_MS = 1000, POLL_IDLE_MS = 5000, POLL_LIMITED_MS = 15000;

let selected = null;       // the id of the job shown in the detail panel
let shownFinal = null;     // the id of the finished job whose result the panel holds
let plotlyLoading = null;  // the promise of plotly.js, fetched when first asked for

function headers(extra) {
  const h = Object.assign({}, extra || {});
  const key = $("key").value.trim();
  if (key) h["X-API-Key"] = key;
  return h;
}

async function api(path, options) {
  const opts = Object.assign({}, options || {});
  opts.headers = headers(opts.headers);
  const r = await fetch(path, opts);
  if (!r.ok) {
    let detail = `${r.status} ${r.statusText}`;
    try {
      const doc = await r.json();
      detail = doc.detail || doc.title || detail;
      if (doc.errors && doc.errors.length) {
        detail += ": " + doc.errors.map((e) => `${e.loc}: ${e.msg}`).join("; ");
      }
    } catch (e) { /* not JSON: keep the status line */ }
    const err = new Error(detail);
    err.status = r.status;
    throw err;
  }
  return r;
}

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function fmt(v) {
  if (typeof v === "number") return Number.isInteger(v) ? v.toLocaleString("en") : v.toPrecision(4);
  if (Array.isArray(v)) return "[" + v.map(fmt).join(", ") + "]";
  return String(v);
}

function progressCell(job) {
  const p = job.progress || {};
  if (job.state === "succeeded") return el("span", {}, "done");
  if (job.state !== "running") return el("span", {}, job.state === "queued" ? "waiting" : "");
  const cell = el("span", {});
  if (typeof p.volume_decided === "number") {
    cell.append(el("progress", { max: "1", value: String(p.volume_decided) }), ` ${(100 * p.volume_decided).toFixed(1)} %`);
  }
  const parts = [];
  if (p.boxes != null) parts.push(`${fmt(p.boxes)} boxes`);
  if (p.iteration != null) parts.push(`iteration ${p.iteration}`);
  if (p.seconds != null) parts.push(`${p.seconds.toFixed(1)} s`);
  if (parts.length) cell.append(" " + parts.join(", "));
  return cell;
}

// Returns the wait before the next poll.
async function refreshJobs() {
  try {
    const page = await (await api("/v1/jobs?limit=25")).json();
    const rows = $("job-rows");
    rows.replaceChildren(...page.items.map((job) => {
      const tr = el("tr", { "data-job": job.id, "data-state": job.state },
        el("td", {}, el("code", {}, job.id.slice(0, 8))),
        el("td", {}, job.kind),
        el("td", { class: `state state-${job.state}` }, job.state),
        el("td", {}, progressCell(job)),
        el("td", {}, new Date(job.created_at).toLocaleTimeString()));
      if (job.id === selected) tr.classList.add("selected");
      tr.addEventListener("click", () => select(job.id));
      return tr;
    }));
    $("jobs-status").textContent = page.items.length ? "" : "no jobs yet";
    $("jobs-status").classList.remove("error");
    if (selected) {
      const job = page.items.find((j) => j.id === selected);
      if (job) await showJob(job);
    }
    return page.items.some((j) => !FINAL.has(j.state)) ? POLL_ACTIVE_MS : POLL_IDLE_MS;
  } catch (err) {
    const why = err.status === 401 ? "enter the API key of your tenant"
      : err.status === 429 ? "the server's rate limit: waiting" : `cannot list jobs: ${err.message}`;
    $("jobs-status").textContent = why;
    $("jobs-status").classList.add("error");
    return err.status === 429 ? POLL_LIMITED_MS : POLL_IDLE_MS;
  }
}

let timer = null;
async function poll() {  // also called at once after a submission or a new key
  clearTimeout(timer);
  const wait = await refreshJobs();
  clearTimeout(timer);
  timer = setTimeout(poll, wait);
}

async function select(id) {
  selected = id;
  shownFinal = null;
  $("detail").hidden = false;
  $("detail-id").textContent = id;
  for (const part of ["detail-summary", "detail-witness", "plot3d"]) $(part).replaceChildren();
  $("picture-box").hidden = true;
  $("plot3d-button").hidden = true;
  $("plot3d-status").textContent = "";
  const job = await (await api(`/v1/jobs/${id}`)).json();
  await showJob(job);
}

async function showJob(job) {
  const state = $("detail-state");
  state.className = `state state-${job.state}`;
  state.textContent = job.state + (job.error ? `: ${job.error.message}` : "");
  if (job.state !== "succeeded" || shownFinal === job.id) return;
  shownFinal = job.id;
  const doc = await (await api(`/v1/jobs/${job.id}/result?limit=1`)).json();
  showResult(job, doc.result, doc.boxes);
  if (job.kind !== "check") await showPicture(job);
  $("plot3d-button").hidden = !(job.kind === "verify" || job.kind === "map" || job.kind === "orient");
}

function dl(pairs) {
  const d = el("dl", {});
  for (const [k, v] of pairs) if (v !== undefined && v !== null) d.append(el("dt", {}, k), el("dd", {}, fmt(v)));
  return d;
}

function showResult(job, res, boxes) {
  const out = $("detail-summary");
  const stats = res.stats || {};
  if (res.verdict !== undefined) {
    out.append(el("p", { class: `verdict verdict-${res.verdict}`, id: "verdict" }, `verdict: ${res.verdict}`));
  }
  if (job.kind === "synthesize") {
    out.append(el("p", { class: `verdict verdict-${res.certified}`, id: "verdict" },
      res.certified ? "certified design" : "not certified"), el("p", {}, res.message || ""));
    out.append(dl([["objective", res.objective], ["sampled relaxation", res.relaxation], ["gap", res.gap],
      ["iterations", res.iterations], ["design", JSON.stringify(res.design)]]));
    return;
  }
  if (job.kind === "check") {
    out.append(el("p", { class: `verdict verdict-${res.feasible}`, id: "verdict" }, res.feasible ? "feasible" : "not feasible"));
  }
  if (res.volumes) {
    const v = res.volumes;
    out.append(dl([["inside", v.inside], ["outside", v.outside], ["undecided", v.undecided], ["total", v.total]]));
  }
  out.append(dl([["boxes", stats.boxes], ["LPs", stats.lps], ["seconds", stats.seconds], ["status", stats.status],
    ["undecided boxes", boxes && boxes.total ? boxes.total.undecided : undefined]]));
  const w = res.witness;
  if (w) {
    $("detail-witness").append(el("h3", {}, "Witness: proven outside"),
      dl([["pose", w.pose], ["wrench not producible", w.wrench], ["box min", w.box.min], ["box max", w.box.max]]));
  }
}

async function showPicture(job) {
  try {
    const blob = await (await api(`/v1/web/jobs/${job.id}/picture?format=svg`)).blob();
    const img = $("picture");
    if (img.src) URL.revokeObjectURL(img.src);
    img.src = URL.createObjectURL(blob);
    $("picture-caption").textContent = job.kind === "synthesize" ? "the synthesized geometry" : "the result over the workspace";
    $("picture-box").hidden = false;
  } catch (err) {
    $("picture-caption").textContent = `no picture: ${err.message}`;
    $("picture-box").hidden = false;
  }
}

function loadPlotly() {
  if (!plotlyLoading) {
    plotlyLoading = new Promise((resolve, reject) => {
      const s = el("script", { src: "/web/plotly.min.js" });
      s.onload = () => resolve(window.Plotly);
      s.onerror = () => reject(new Error("plotly is not installed on this server"));
      document.head.append(s);
    });
  }
  return plotlyLoading;
}

async function show3d() {
  const id = selected;
  $("plot3d-status").textContent = "loading ...";
  try {
    const [Plotly, fig] = await Promise.all([
      loadPlotly(),
      api(`/v1/web/jobs/${id}/picture?format=plotly`).then((r) => r.json()),
    ]);
    $("plot3d").style.minHeight = "600px";
    await Plotly.newPlot("plot3d", fig.data, fig.layout, { responsive: true });
    $("plot3d-status").textContent = "drag to turn, scroll to zoom";
  } catch (err) {
    $("plot3d-status").textContent = `no 3-D plot: ${err.message}`;
  }
}

async function submit(ev) {
  ev.preventDefault();
  const status = $("submit-status");
  status.classList.remove("error");
  const file = $("file").files[0];
  if (!file) { status.textContent = "choose a problem or spec file first"; status.classList.add("error"); return; }
  status.textContent = `reading ${file.name} ...`;
  try {
    const text = await file.text();
    const parsed = await (await api("/v1/web/parse", { method: "POST", headers: { "Content-Type": "text/plain" }, body: text })).json();
    const kind = $("kind").value === "auto" ? parsed.kind : $("kind").value;
    const body = kind === "synthesize" ? { kind, spec: parsed.document } : { kind, problem: parsed.document };
    const job = await (await api("/v1/jobs", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    })).json();
    status.textContent = `submitted ${file.name} as ${kind} job ${job.id.slice(0, 8)}`;
    await select(job.id);
    await poll();
  } catch (err) {
    status.textContent = `${file.name}: ${err.message}`;
    status.classList.add("error");
  }
}

$("submit-form").addEventListener("submit", submit);
$("plot3d-button").addEventListener("click", show3d);
$("key").addEventListener("change", poll);
poll();
