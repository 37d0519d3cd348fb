// The Tessera farm dashboard: jobs, tasks, frames, workers. No data lives in the page: it
// signs in once (POST /api/v1/session sets an HttpOnly session cookie), then reads the
// REST API; every change repeats the CSRF cookie in the X-CSRF-Token header.
"use strict";

const $ = (id) => document.getElementById(id);
const LIVE = ["waiting", "queued", "active", "paused"];
const TERMINAL = ["completed", "failed", "cancelled"];
const TASK_PAGE = 100;
const JOB_PAGE = 50;
const me = { name: "", role: "" };
const view = { tab: "jobs", job: null, jobOffset: 0, taskOffset: 0 };

function csrf() {
  const m = document.cookie.match(/(?:^|;\s*)tessera_csrf=([^;]+)/);
  return m ? decodeURIComponent(m[1]) : "";
}

async function api(path, { method = "GET", body, raw = false } = {}) {
  const headers = {};
  if (method !== "GET") headers["X-CSRF-Token"] = csrf();
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch("/api/v1" + path, { method, headers, credentials: "same-origin",
    body: body === undefined ? undefined : JSON.stringify(body) });
  if (r.status === 401) { signedOut(); throw new Error("signed out: sign in again"); }
  if (!r.ok) { const e = await r.json().catch(() => ({})); throw new Error(e.message || r.statusText); }
  if (raw) return r;
  return r.status === 204 ? null : r.json();
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") node.className = v; else if (k.startsWith("on")) node[k] = v; else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c instanceof Node ? c : String(c ?? ""));
  return node;
}
function row(...cells) { return el("tr", {}, ...cells.map((c) => c instanceof Node && c.tagName === "TD" ? c : el("td", {}, c))); }
function bar(percent) {
  const p = Math.max(0, Math.min(100, percent || 0));
  const i = el("i"); i.style.width = p.toFixed(0) + "%";
  return el("td", {}, el("span", { class: "bar" }, i), ` ${p.toFixed(1)}%`);
}
function when(t) { return t ? new Date(t * 1000).toLocaleString() : ""; }
function ago(t) {
  if (!t) return "";
  const s = Math.max(0, Date.now() / 1000 - t);
  return s < 90 ? `${s.toFixed(0)} s ago` : s < 5400 ? `${(s / 60).toFixed(0)} min ago` : when(t);
}
function duration(seconds) {
  if (seconds === null || seconds === undefined) return "";
  const s = Math.round(seconds);
  return s >= 3600 ? `${Math.floor(s / 3600)}h${Math.floor(s % 3600 / 60)}m` : `${Math.floor(s / 60)}m${s % 60}s`;
}
function say(message) { $("status").textContent = message || ""; }
function act(label, action, cls = "") {
  return el("button", { class: cls, "data-action": label, onclick: async (ev) => {
    ev.stopPropagation();
    try { await action(); say(""); } catch (e) { say(e.message); }
    refresh();
  } }, label);
}
const isWrangler = () => me.role === "wrangler" || me.role === "admin";
const mayControl = (job) => isWrangler() || job.submitted_by === me.name;

// -- session ---------------------------------------------------------------------------

function signedOut() {
  me.name = me.role = "";
  $("app").hidden = $("tabs").hidden = $("logout").hidden = true;
  $("login").hidden = false; $("who").textContent = "";
}
function signedIn(session) {
  me.name = session.name; me.role = session.role;
  $("who").textContent = `${session.name} (${session.role})`;
  $("login").hidden = true; $("app").hidden = $("tabs").hidden = $("logout").hidden = false;
  listen(); refresh();
}
$("login").onsubmit = async (ev) => {
  ev.preventDefault();
  try {
    const session = await api("/session", { method: "POST", body: { token: $("token").value.trim() } });
    $("token").value = ""; say(""); signedIn(session);
  } catch (e) { say(e.message); }
};
$("logout").onclick = async () => { await api("/session", { method: "DELETE" }).catch(() => null); stopListening(); signedOut(); };

// -- navigation ------------------------------------------------------------------------

for (const b of document.querySelectorAll("#tabs button")) {
  b.onclick = () => {
    view.tab = b.dataset.view;
    for (const o of document.querySelectorAll("#tabs button")) o.classList.toggle("on", o === b);
    for (const name of ["jobs", "workers", "recent"]) $("view-" + name).hidden = name !== view.tab;
    refresh();
  };
}
for (const id of ["f-name", "f-state", "f-pool", "f-owner", "f-archived"]) $(id).oninput = () => { view.jobOffset = 0; refresh(); };
$("jobs-prev").onclick = () => { view.jobOffset = Math.max(0, view.jobOffset - JOB_PAGE); refresh(); };
$("jobs-next").onclick = () => { view.jobOffset += JOB_PAGE; refresh(); };
$("t-state").oninput = () => { view.taskOffset = 0; refresh(); };
$("tasks-prev").onclick = () => { view.taskOffset = Math.max(0, view.taskOffset - TASK_PAGE); refresh(); };
$("tasks-next").onclick = () => { view.taskOffset += TASK_PAGE; refresh(); };

// -- jobs ------------------------------------------------------------------------------

function jobQuery() {
  const q = new URLSearchParams({ limit: JOB_PAGE, offset: view.jobOffset, archived: $("f-archived").value });
  const state = $("f-state").value;
  for (const s of state === "live" ? LIVE : state ? [state] : []) q.append("state", s);
  if ($("f-name").value.trim()) q.set("name", $("f-name").value.trim());
  if ($("f-pool").value.trim()) q.set("pool", $("f-pool").value.trim());
  if ($("f-owner").value.trim()) q.set("submitted_by", $("f-owner").value.trim());
  return q;
}

async function refreshJobs() {
  const page = await api("/jobs?" + jobQuery());
  $("jobcount").textContent = page.total ? `${view.jobOffset + 1}-${view.jobOffset + page.jobs.length} of ${page.total}` : "no jobs";
  $("jobs-prev").disabled = view.jobOffset === 0;
  $("jobs-next").disabled = view.jobOffset + page.jobs.length >= page.total;
  const body = $("jobs"); body.replaceChildren();
  for (const job of page.jobs) {
    const waitsFor = job.depends_on.filter((d) => d.state !== "completed").map((d) => d.name);
    const state = el("td", { class: job.state, title: waitsFor.length ? "waiting for " + waitsFor.join(", ") : "" }, job.state);
    const tr = row(job.name, state, bar(job.progress?.percent),
      job.progress && !TERMINAL.includes(job.state) ? duration(job.progress.eta_seconds) : "", job.priority, job.pool, job.submitted_by, when(job.created_at));
    tr.dataset.job = job.id;
    if (job.id === view.job) tr.className = "sel";
    tr.onclick = () => openJob(job.id);
    body.appendChild(tr);
  }
  if (view.job) await refreshJob(view.job);
}

function openJob(jobId) { view.job = jobId; view.taskOffset = 0; $("t-state").value = ""; shownPreviews.clear(); refresh(); }

// The buttons a job's state allows (the farm's state machine answers 409 to the others).
function jobActions(job) {
  const tasks = job.progress?.tasks || {};
  const retriable = (tasks.failed || 0) + (tasks.cancelled || 0) > 0;
  const post = (op, q = "") => () => api(`/jobs/${job.id}/${op}${q}`, { method: "POST" });
  const out = [];
  if (["waiting", "queued", "active"].includes(job.state)) {
    out.push(act("Pause", post("pause")));
    if ((tasks.active || 0) > 0) out.push(act("Pause and stop running", post("pause", "?stop_running=true")));
  }
  if (job.state === "paused") out.push(act("Resume", post("resume")));
  if (LIVE.includes(job.state)) out.push(act("Cancel", post("cancel"), "danger"));
  if (retriable && job.state !== "submitting") out.push(act("Retry failed", post("retry")));
  if (TERMINAL.includes(job.state)) {
    out.push(job.archived_at ? act("Unarchive", post("unarchive")) : act("Archive", post("archive")));
    out.push(act("Delete", async () => {
      if (!confirm(`Delete job ${job.name} with its tasks, logs and frames on the server?`)) return;
      await api(`/jobs/${job.id}`, { method: "DELETE" }); view.job = null;
    }, "danger"));
  }
  return out;
}

async function refreshJob(jobId) {
  let job;
  try { job = await api(`/jobs/${jobId}`); } catch (e) { view.job = null; $("job").hidden = true; throw e; }
  $("job").hidden = false;
  $("job-name").textContent = job.name;
  $("job-state").textContent = job.state + (job.archived_at ? " (archived)" : ""); $("job-state").className = "state " + job.state;
  const spec = job.spec || {};
  const split = spec.split ? `${spec.split.mode}${spec.split.tiles_x ? ` ${spec.split.tiles_x}x${spec.split.tiles_y}` : ""}` : "frames";
  const facts = [["id", job.id], ["message", job.message], ["submitted by", job.submitted_by],
    ["stage", spec.stage || ""], ["frames", spec.frames || ""], ["split", split],
    ["overrides", Object.entries(spec.overrides || {}).filter(([, v]) => v !== null).map(([k, v]) => `${k} ${Array.isArray(v) ? v.join("x") : v}`).join(", ")],
    ["retries", spec.max_retries ?? ""], ["max workers", spec.max_workers ?? ""],
    ["tasks", Object.entries(job.progress?.tasks || {}).filter(([, n]) => n).map(([s, n]) => `${n} ${s}`).join(", ")],
    ["frames done", job.progress ? `${job.progress.frames_done} of ${job.progress.frames_total}` : ""],
    ["submitted", when(job.created_at)], ["started", when(job.started_at)], ["finished", when(job.finished_at)]];
  $("job-facts").replaceChildren(...facts.filter(([, v]) => v !== "" && v !== null).flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)]));
  const control = mayControl(job);
  $("job-actions").replaceChildren(...(control ? jobActions(job) : [el("span", { class: "muted" }, "only its owner or a wrangler can change this job")]));
  const editable = control && LIVE.includes(job.state);
  $("job-edit").hidden = !editable;
  if (editable && document.activeElement !== $("job-priority")) $("job-priority").value = job.priority;
  if (editable && document.activeElement !== $("job-pool")) $("job-pool").value = job.pool;
  $("job-priority-set").onclick = async () => {
    try { await api(`/jobs/${job.id}`, { method: "PATCH", body: { priority: Number($("job-priority").value) } }); say(""); } catch (e) { say(e.message); }
    refresh();
  };
  $("job-pool-set").onclick = async () => {
    try { await api(`/jobs/${job.id}`, { method: "PATCH", body: { pool: $("job-pool").value.trim() } }); say(""); } catch (e) { say(e.message); }
    refresh();
  };
  refreshDependencies(job, control);
  await Promise.all([refreshErrors(job), refreshTasks(job, control), refreshPreviews(job, control)]);
}

// The jobs it waits for (a wrangler or its owner may remove one, or add one while it has
// not started) and the jobs waiting for it; a name opens that job.
function refreshDependencies(job, control) {
  const link = (d) => el("td", {}, el("a", { href: "#", onclick: (ev) => { ev.preventDefault(); openJob(d.id); } }, d.name));
  const body = $("job-deps"); body.replaceChildren();
  for (const d of job.depends_on) {
    const remove = control ? [act("Remove", () => api(`/jobs/${job.id}/dependencies/${d.id}`, { method: "DELETE" }))] : [];
    const tr = row("waits for", link(d), el("td", { class: d.state }, d.state), el("td", {}, ...remove));
    tr.dataset.dependency = d.id; body.appendChild(tr);
  }
  for (const d of job.dependents) {
    const tr = row("waited for by", link(d), el("td", { class: d.state }, d.state), "");
    tr.dataset.dependent = d.id; body.appendChild(tr);
  }
  if (!body.children.length) body.appendChild(row(el("td", { colspan: 4, class: "muted" }, "none")));
  $("job-dep-add").hidden = !(control && !job.started_at && ["waiting", "queued", "paused"].includes(job.state));
  $("job-dep-add-set").onclick = async () => {
    const ids = $("job-dep-id").value.split(",").map((x) => x.trim()).filter(Boolean);
    try { await api(`/jobs/${job.id}/dependencies`, { method: "POST", body: { depends_on: ids } }); $("job-dep-id").value = ""; say(""); }
    catch (e) { say(e.message); }
    refresh();
  };
}

async function refreshErrors(job) {
  const groups = await api(`/jobs/${job.id}/errors`);
  const body = $("job-errors"); body.replaceChildren();
  if (!groups.length) body.appendChild(row(el("td", { colspan: 6, class: "muted" }, "no failed attempts")));
  for (const g of groups) body.appendChild(row(g.reason, el("td", { class: "error-text" }, g.message), g.count, g.tasks, g.workers.join(", "), ago(g.last_at)));
}

async function refreshTasks(job, control) {
  // One page at a time: the API pages a 100,000-task job (its whole list was 31 MB).
  const q = new URLSearchParams({ limit: TASK_PAGE, offset: view.taskOffset });
  if ($("t-state").value) q.append("state", $("t-state").value);
  const r = await api(`/jobs/${job.id}/tasks?${q}`, { raw: true });
  const tasks = await r.json();
  const total = Number(r.headers.get("X-Total-Count") || tasks.length);
  $("taskcount").textContent = `(${total})`;
  $("taskpage").textContent = total ? `${view.taskOffset + 1}-${view.taskOffset + tasks.length} of ${total}` : "none";
  $("tasks-prev").disabled = view.taskOffset === 0;
  $("tasks-next").disabled = view.taskOffset + tasks.length >= total;
  const body = $("tasks"); body.replaceChildren();
  for (const t of tasks) {
    const buttons = el("td", {}, act("Log", () => showLog(t)));
    if (control && ["failed", "cancelled", "completed"].includes(t.state)) {
      buttons.appendChild(act(t.state === "completed" ? "Requeue" : "Retry", () => api(`/tasks/${t.id}/retry`, { method: "POST" })));
    }
    const tr = row(t.index, t.name, t.frames.length > 3 ? `${t.frames[0]}-${t.frames[t.frames.length - 1]}` : t.frames.join(","),
      el("td", { class: t.state }, t.state), t.runs ?? t.attempts, t.worker_name || "", bar(100 * t.progress),
      t.render_seconds ? `${t.render_seconds.toFixed(2)} s` : "", el("td", { class: "error-text" }, t.last_error), buttons);
    tr.dataset.task = t.id;
    body.appendChild(tr);
  }
}

async function showLog(task) {
  const log = await api(`/tasks/${task.id}/log`);
  $("logtask").textContent = `of ${task.name}`;
  $("log").textContent = log.chunks.map((c) => c.text).join("\n") || "(empty)";
}

// Previews are plain <img> requests: the session cookie goes with them.
const shownPreviews = new Set();
function thumb(jobId, output, caption, extra) {
  const img = el("img", { src: `/api/v1/jobs/${jobId}/outputs/${output.id}/preview`, alt: caption, loading: "lazy" });
  return el("figure", { "data-output": output.id }, img, el("figcaption", {}, caption, ...(extra || [])));
}

async function refreshPreviews(job, control) {
  const outs = await api(`/jobs/${job.id}/outputs`);
  $("framecount").textContent = `(${outs.length} files)`;
  const box = $("previews");
  if (box.dataset.job !== job.id) { box.replaceChildren(); box.dataset.job = job.id; shownPreviews.clear(); }
  const ids = new Set(outs.map((o) => String(o.id)));
  for (const fig of [...box.children]) if (!ids.has(fig.dataset.output)) { fig.remove(); shownPreviews.delete(fig.dataset.output); }
  for (const o of outs.slice(0, 96)) {
    if (shownPreviews.has(String(o.id))) continue;
    shownPreviews.add(String(o.id));
    const extra = control ? [act("Re-render", () => api(`/jobs/${job.id}/frames/${o.frame}/retry`, { method: "POST" }))] : [];
    box.appendChild(thumb(job.id, o, `${o.frame}: ${o.name.split("/").pop()}`, extra));
  }
}

// -- workers ---------------------------------------------------------------------------

function cpu(host) { return host ? `${host.cpu_percent.toFixed(0)}% of ${host.cpu_count} (load ${host.load1})` : ""; }
function memory(host) {
  if (!host) return "";
  const used = host.memory_total_mb - host.memory_available_mb;
  return `${(used / 1024).toFixed(1)} / ${(host.memory_total_mb / 1024).toFixed(1)} GB`;
}

async function refreshWorkers() {
  const [workers, jobs] = await Promise.all([api("/workers"), api("/jobs?limit=200")]);
  const names = new Map(jobs.jobs.map((j) => [j.id, j.name]));
  const body = $("workers"); body.replaceChildren();
  for (const w of workers) {
    const controls = el("td");
    if (isWrangler()) {
      if (w.enabled) {
        controls.appendChild(act("Drain", () => api(`/workers/${w.id}/disable`, { method: "POST" })));
        controls.appendChild(act("Disable now", () => api(`/workers/${w.id}/disable?stop_running=true`, { method: "POST" }), "danger"));
      }
      else controls.appendChild(act("Enable", () => api(`/workers/${w.id}/enable`, { method: "POST" })));
    }
    const tr = row(w.name, w.hostname, el("td", { class: w.state }, w.state), w.enabled ? "yes" : "drained",
      cpu(w.host), memory(w.host), w.pools.join(", "), w.tags.join(", "),
      w.warm_job_id ? names.get(w.warm_job_id) || w.warm_job_id : "", ago(w.last_seen_at), controls);
    tr.dataset.worker = w.name;
    body.appendChild(tr);
  }
}

// -- last rendered ---------------------------------------------------------------------

async function refreshRecent() {
  const outs = await api("/outputs/recent?limit=48");
  const box = $("recent");
  const key = outs.map((o) => o.id).join(",");
  if (box.dataset.key === key) return;
  box.dataset.key = key; box.replaceChildren();
  if (!outs.length) box.append(el("p", { class: "muted" }, "nothing rendered yet"));
  for (const o of outs) {
    const fig = thumb(o.job_id, o, `${o.job_name} · frame ${o.frame} · ${ago(o.created_at)}`);
    fig.onclick = () => { view.job = o.job_id; document.querySelector('#tabs button[data-view="jobs"]').click(); };
    box.appendChild(fig);
  }
}

// -- refresh and live updates ----------------------------------------------------------

let refreshing = null;
async function refresh() {
  if (!me.name) return;
  if (refreshing) return refreshing;
  refreshing = (async () => {
    try {
      if (view.tab === "jobs") await refreshJobs();
      else if (view.tab === "workers") await refreshWorkers();
      else await refreshRecent();
    } catch (e) { say(e.message); } finally { refreshing = null; }
  })();
  return refreshing;
}

// The event stream carries the session cookie like any same-origin request.
let source = null;
let pending = 0;
function listen() {
  stopListening();
  source = new EventSource("/api/v1/events");
  // At most one refresh a second however busy the farm is (a thousand workers' progress
  // events would otherwise be a refresh each).
  const poke = () => { if (!pending) pending = setTimeout(() => { pending = 0; refresh(); }, 1000); };
  for (const kind of ["job", "task", "progress", "frame", "worker", "blocklist"]) source.addEventListener(kind, poke);
}
function stopListening() { if (source) { source.close(); source = null; } }

setInterval(refresh, 5000);
api("/session").then(signedIn, () => signedOut());
