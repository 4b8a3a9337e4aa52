// stylevla view: the page's script. Plain DOM, no framework, nothing loaded from elsewhere.
// State lives in `S`; the URL hash (#sample=ID, #scenario=ID, #run=ID, #episode=ID) says what
// is shown, so a link or a reload opens the same view.
"use strict";

const S = {
  info: null,          // /api/folders
  scenarios: [],       // /api/scenarios
  filters: {},         // facet -> chosen value ("" = any)
  shownScenarios: 200,
  scenario: null,      // /api/scenario/ID
  rollout: 0,
  sample: null,        // /api/sample/ID
  hiddenStyles: new Set(),
  hiddenRuns: new Set(),
  runs: {},            // folder id -> /api/run
  drives: {},          // folder id -> /api/drive
  episodes: {},        // "fid/eid" -> /api/episode
  episodeId: null,
  tick: 0,
  playing: null,
};

const FACETS = [
  ["source", "source", (s) => s.sources],
  ["country", "country", (s) => [s.country]],
  ["map", "map", (s) => [s.map]],
  ["split", "split", (s) => s.splits],
  ["style", "style", (s) => Object.keys(s.styles)],
  ["end_reason", "end reason", (s) => Object.keys(s.end_reasons)],
  ["failure", "failure", (s) => Object.keys(s.failures)],
];
const METRIC_COLUMNS = [
  ["score", "Score", 3], ["ade", "ADE (m)", 3], ["fde", "FDE (m)", 3], ["kce", "KCE (m)", 3],
  ["mae_v", "MAE_v", 3], ["mae_heading", "MAE_θ", 4], ["psr", "PSR", 0], ["mr", "MR", 0],
];

// ---------------------------------------------------------------- helpers
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}
function add(parent, ...children) {
  for (const c of children) if (c !== null && c !== undefined && c !== false) parent.append(c);
  return parent;
}
function svgEl(tag, attrs = {}) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  return e;
}
function fmt(v, digits) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  return typeof v === "number" ? v.toFixed(digits) : String(v);
}
function numCell(v, digits, key) {
  return el("td", {class: "num", "data-key": key, "data-value": v === null || v === undefined ? "" : v,
                   text: fmt(v, digits)});
}
async function api(path) {
  const r = await fetch(path);
  if (!r.ok) throw new Error(`${path}: ${r.status}`);
  return r.json();
}
function colour(style) { return (S.info && S.info.colours[style]) || "#ff00ff"; }
function setHash(key, value) {
  const h = `#${key}=${encodeURIComponent(value)}`;
  if (location.hash !== h) history.replaceState(null, "", h);
}
function showTab(name) {
  for (const b of document.querySelectorAll("#tabs button")) b.classList.toggle("active", b.dataset.tab === name);
  for (const t of ["scenario", "runs", "drive"]) document.getElementById(`${t}-view`).hidden = t !== name;
}

// A table whose headers sort it (numbers by data-value, nulls last); `rows` are <tr>s.
function sortableTable(headers, rows, cls, initial) {
  const tbody = el("tbody");
  const thead = el("thead");
  const tr = el("tr");
  const table = el("table", {class: `sortable ${cls || ""}`}, thead, tbody);
  let state = initial || null;  // {col, dir}
  headers.forEach((h, i) => {
    const th = el("th", {text: h.label || h, "data-col": i, "data-key": h.key || null});
    th.addEventListener("click", () => {
      const dir = state && state.col === i && state.dir === "desc" ? "asc" : "desc";
      state = {col: i, dir};
      render();
    });
    tr.append(th);
  });
  thead.append(tr);
  function key(row, i) {
    const td = row.children[i];
    if (!td) return null;
    const v = td.dataset.value;
    if (v !== undefined) return v === "" ? null : Number(v);
    return td.textContent;
  }
  function render() {
    let sorted = rows.slice();
    if (state && state.fn) {
      sorted.sort(state.fn);
    } else if (state) {
      sorted.sort((a, b) => {
        const x = key(a, state.col), y = key(b, state.col);
        if (x === null && y === null) return 0;
        if (x === null) return 1;
        if (y === null) return -1;
        const c = typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y));
        return state.dir === "asc" ? c : -c;
      });
    }
    for (const th of thead.querySelectorAll("th")) {
      th.classList.toggle("sorted-asc", !!state && Number(th.dataset.col) === state.col && state.dir === "asc");
      th.classList.toggle("sorted-desc", !!state && Number(th.dataset.col) === state.col && state.dir === "desc");
    }
    tbody.replaceChildren(...sorted.slice(0, table.limit || sorted.length));
  }
  table.sortBy = (col, dir) => { state = {col, dir}; render(); };
  table.sortWith = (fn, col) => { state = {col, dir: "desc", fn}; render(); };
  table.render = render;
  render();
  return table;
}

// ---------------------------------------------------------------- folders and problems
function renderFolders() {
  const ul = document.getElementById("folders");
  ul.replaceChildren(...S.info.folders.map((f) =>
    el("li", {class: `folder kind-${f.kind.replace(/ /g, "-")}`, "data-folder": f.id, title: f.path},
       el("b", {text: f.kind}), " ", f.name, f.linked_from ? el("i", {text: ` (via ${f.linked_from})`}) : null)));
}
function renderProblems(list) {
  const box = document.getElementById("problems");
  const all = [...new Set(list || [])];
  box.hidden = all.length === 0;
  box.replaceChildren(...all.map((p) => el("div", {class: "problem", text: p})));
}

// ---------------------------------------------------------------- scenario list
function matches(s, skip) {
  for (const [facet, , values] of FACETS) {
    if (facet === skip) continue;
    const want = S.filters[facet];
    if (want && !values(s).includes(want)) return false;
  }
  return true;
}
function renderFilters() {
  const box = document.getElementById("filters");
  box.replaceChildren();
  for (const [facet, label, values] of FACETS) {
    const counts = new Map();
    for (const s of S.scenarios) {
      if (!matches(s, facet)) continue;
      for (const v of values(s)) counts.set(v, (counts.get(v) || 0) + 1);
    }
    const all = new Set(S.scenarios.flatMap(values));
    if (all.size === 0) continue;
    const sel = el("select", {id: `filter-${facet}`, "data-facet": facet});
    const total = S.scenarios.filter((s) => matches(s, facet)).length;
    sel.append(el("option", {value: "", text: `any ${label} (${total})`}));
    for (const v of [...all].sort()) {
      sel.append(el("option", {value: v, text: `${v} (${counts.get(v) || 0})`, selected: S.filters[facet] === v}));
    }
    sel.addEventListener("change", () => { S.filters[facet] = sel.value; S.shownScenarios = 200; renderScenarioList(); });
    box.append(el("label", {class: "filter"}, label, sel));
  }
}
function renderScenarioList() {
  renderFilters();
  const shown = S.scenarios.filter((s) => matches(s, null));
  document.getElementById("scenario-count").textContent = `${shown.length} of ${S.scenarios.length}`;
  const ul = document.getElementById("scenarios");
  ul.replaceChildren(...shown.slice(0, S.shownScenarios).map((s) => {
    const n = s.instances || s.samples || s.episodes;
    const fails = Object.values(s.failures).reduce((a, b) => a + b, 0);
    return el("li", {class: `scenario${S.scenario && S.scenario.id === s.id ? " selected" : ""}`, "data-id": s.id,
                     onclick: () => openScenario(s.id)},
              el("span", {class: "sid", text: s.id}),
              el("span", {class: "count", "data-count": n, text: `${n}`}),
              fails ? el("span", {class: "fails", text: `${fails} failed`}) : null);
  }));
  const more = document.getElementById("more-scenarios");
  more.hidden = shown.length <= S.shownScenarios;
  more.onclick = () => { S.shownScenarios += 500; renderScenarioList(); };
}

// ---------------------------------------------------------------- one scenario
async function openScenario(id, sampleId) {
  S.scenario = await api(`/api/scenario/${encodeURIComponent(id)}`);
  let ri = 0, si = 0;
  if (sampleId) {
    S.scenario.rollouts.forEach((r, i) => r.steps.forEach((s, j) => { if (s.id === sampleId) { ri = i; si = j; } }));
  }
  S.rollout = ri;
  document.getElementById("scenario-empty").hidden = true;
  document.getElementById("scenario-body").hidden = false;
  document.getElementById("scenario-title").textContent = id;
  const sel = document.getElementById("rollout");
  sel.replaceChildren(...S.scenario.rollouts.map((r, i) => el("option", {
    value: i, selected: i === ri,
    text: `problem ${r.planning_problem_id} · ${r.style} (${r.steps.length} steps${r.end_reason ? `, ${r.end_reason}` : ""})`,
  })));
  sel.onchange = () => { S.rollout = Number(sel.value); setupSlider(0); };
  document.getElementById("sample-area").hidden = S.scenario.rollouts.length === 0;
  if (S.scenario.rollouts.length) setupSlider(si);
  renderScenarioList();
  showTab("scenario");
  renderScenarioEpisodes(id);
}
function setupSlider(index) {
  const steps = S.scenario.rollouts[S.rollout].steps;
  const slider = document.getElementById("step");
  slider.max = String(steps.length - 1);
  slider.value = String(index);
  slider.oninput = () => openSample(steps[Number(slider.value)].id);
  openSample(steps[index].id);
}
async function openSample(id) {
  const steps = S.scenario.rollouts[S.rollout].steps;
  const i = steps.findIndex((s) => s.id === id);
  const st = steps[i];
  document.getElementById("step-label").textContent =
    `${i + 1}/${steps.length} · step ${st.step}${st.time_s !== null && st.time_s !== undefined ? ` · t = ${fmt(st.time_s, 1)} s` : ""}`;
  const token = (S.sampleToken = (S.sampleToken || 0) + 1);
  const sample = await api(`/api/sample/${encodeURIComponent(id)}`);
  if (token !== S.sampleToken) return;  // the slider moved on while this one loaded
  S.sample = sample;
  setHash("sample", id);
  renderSample();
}
function renderSample() {
  const s = S.sample;
  const bits = [`sample ${s.id}`, `style ${s.style}`];
  if (s.split) bits.push(`split ${s.split}`);
  if (s.kept !== undefined && s.kept !== null) bits.push(s.kept ? "kept" : "not kept");
  if (typeof s.conformance === "number") bits.push(`conformance ${fmt(s.conformance, 1)}`);
  const line = document.getElementById("sample-line");
  line.textContent = bits.join(" · ");
  line.dataset.sample = s.id;
  for (const view of ["bev", "fpv"]) {
    const frame = s.frames.find((f) => f.view === view);
    const box = document.getElementById(`${view}-frame`);
    box.hidden = !frame;
    if (frame) document.getElementById(`${view}-img`).src = frame.url;
  }
  renderToggles();
  drawOverlay();
  renderAnswers();
  document.getElementById("prompt").textContent = s.prompt ? s.prompt.text : "(no prompt: no export has this sample)";
  document.getElementById("prompt-from").textContent = s.prompt ? `— ${s.prompt.from}` : "";
}
function renderToggles() {
  const st = document.getElementById("style-toggles");
  st.replaceChildren(el("b", {text: "planner futures"}));
  for (const style of S.info.styles) {
    if (!S.sample.futures[style]) continue;
    const cb = el("input", {type: "checkbox", "data-style": style, checked: !S.hiddenStyles.has(style)});
    cb.addEventListener("change", () => {
      if (cb.checked) S.hiddenStyles.delete(style); else S.hiddenStyles.add(style);
      drawOverlay();
    });
    st.append(el("label", {class: "toggle"}, cb, el("span", {class: "swatch", style: `background:${colour(style)}`}),
                 style + (style === S.sample.style ? " (own)" : "")));
  }
  const rt = document.getElementById("run-toggles");
  rt.replaceChildren(el("b", {text: "answers"}));
  for (const r of S.sample.runs) {
    const cb = el("input", {type: "checkbox", "data-run": r.run, checked: !S.hiddenRuns.has(r.run)});
    cb.addEventListener("change", () => {
      if (cb.checked) S.hiddenRuns.delete(r.run); else S.hiddenRuns.add(r.run);
      drawOverlay();
    });
    rt.append(el("label", {class: "toggle"}, cb, `${r.name} (${r.model})`));
  }
  rt.hidden = S.sample.runs.length === 0;
}
function drawOverlay() {
  const svg = document.getElementById("bev-overlay");
  svg.replaceChildren();
  const ov = S.sample.overlay;
  if (!ov) { drawSpeeds(); return; }
  svg.setAttribute("viewBox", `0 0 ${ov.size[0]} ${ov.size[1]}`);
  const dashes = ["6 4", "2 3", "10 3 2 3", "1 2"];
  S.sample.runs.forEach((r, ri) => {
    if (S.hiddenRuns.has(r.run)) return;
    for (const a of (ov.answers[r.run] || [])) {
      if (S.hiddenStyles.has(a.style)) continue;
      svg.append(svgEl("polyline", {class: "answer", "data-run": r.run, "data-style": a.style,
        points: a.points.map((p) => p.join(",")).join(" "), stroke: colour(a.style),
        "stroke-dasharray": dashes[ri % dashes.length], fill: "none", "stroke-width": 2}));
    }
  });
  const order = S.info.styles.filter((st) => st !== S.sample.style).concat([S.sample.style]);  // own on top
  for (const style of order) {
    const pts = ov.futures[style];
    if (!pts || S.hiddenStyles.has(style)) continue;
    const own = style === S.sample.style;
    svg.append(svgEl("polyline", {class: "future", "data-style": style, points: pts.map((p) => p.join(",")).join(" "),
      stroke: colour(style), fill: "none", "stroke-width": own ? 4 : 2.5, "stroke-linejoin": "round", opacity: 0.9}));
    for (const p of pts.slice(1)) {
      svg.append(svgEl("circle", {class: "future-dot", "data-style": style, cx: p[0], cy: p[1], r: 3,
                                  fill: colour(style), stroke: "#fff", "stroke-width": 0.8}));
    }
  }
  drawSpeeds();
}
// Speed over the horizon of every shown future (solid) and answer (dashed): where the styles
// differ most, and what the BEV's overlapping lines cannot show.
function drawSpeeds() {
  const svg = document.getElementById("speed-chart");
  svg.replaceChildren();
  const W = 480, H = 220, L = 40, R = 10, T = 12, B = 30;
  const series = [];
  for (const style of S.info.styles) {
    const f = S.sample.futures[style];
    if (f && !S.hiddenStyles.has(style)) series.push({style, states: f, cls: "speed-future", dash: null, width: style === S.sample.style ? 3 : 2});
  }
  const dashes = ["6 4", "2 3", "10 3 2 3", "1 2"];
  S.sample.runs.forEach((r, ri) => {
    if (S.hiddenRuns.has(r.run)) return;
    for (const a of r.answers) {
      if (a.states && !S.hiddenStyles.has(a.style)) series.push({style: a.style, states: a.states, cls: "speed-answer", dash: dashes[ri % dashes.length], width: 1.5, run: r.run});
    }
  });
  const vs = series.flatMap((s) => s.states.map((x) => x[2])).filter((v) => Number.isFinite(v));
  const n = Math.max(1, ...series.map((s) => s.states.length));
  if (vs.length === 0) return;
  let v0 = Math.min(...vs), v1 = Math.max(...vs);
  if (v1 - v0 < 1) { v0 -= 0.5; v1 += 0.5; }
  const x = (i) => L + (W - L - R) * (i + 1) / n, y = (v) => T + (H - T - B) * (1 - (v - v0) / (v1 - v0));
  svg.append(svgEl("line", {x1: L, y1: H - B, x2: W - R, y2: H - B, stroke: "#999"}));
  svg.append(svgEl("line", {x1: L, y1: T, x2: L, y2: H - B, stroke: "#999"}));
  for (const v of [v0, (v0 + v1) / 2, v1]) {
    const t = svgEl("text", {x: L - 4, y: y(v) + 4, "text-anchor": "end", "font-size": 10, fill: "#666"});
    t.textContent = v.toFixed(1);
    svg.append(t);
  }
  for (let i = 0; i < n; i++) {
    const t = svgEl("text", {x: x(i), y: H - B + 14, "text-anchor": "middle", "font-size": 10, fill: "#666"});
    t.textContent = ((i + 1) * 0.5).toFixed(1);
    svg.append(t);
  }
  const lab = svgEl("text", {x: (L + W) / 2, y: H - 4, "text-anchor": "middle", "font-size": 10, fill: "#666"});
  lab.textContent = "t (s) · v (m/s): planner futures solid, answers dashed";
  svg.append(lab);
  for (const s of series) {
    const attrs = {class: s.cls, "data-style": s.style, fill: "none", stroke: colour(s.style), "stroke-width": s.width,
                   points: s.states.map((st, i) => `${x(i)},${y(st[2])}`).join(" ")};
    if (s.dash) attrs["stroke-dasharray"] = s.dash;
    if (s.run) attrs["data-run"] = s.run;
    svg.append(svgEl("polyline", attrs));
  }
}
function renderAnswers() {
  const box = document.getElementById("answers");
  box.replaceChildren();
  if (S.sample.runs.length === 0) {
    box.append(el("p", {text: "No run on the command line has answered this sample."}));
    return;
  }
  const head = el("tr", {}, el("th", {text: "run"}), el("th", {text: "command"}), el("th", {text: "kind"}),
                  el("th", {text: "result"}), ...METRIC_COLUMNS.map(([, h]) => el("th", {text: h})), el("th", {text: "answer"}));
  const body = el("tbody");
  for (const r of S.sample.runs) {
    for (const a of r.answers) {
      const tr = el("tr", {class: `answer-row${a.ok ? "" : " failed"}`, "data-run": r.run, "data-style": a.style,
                           "data-counterfactual": a.counterfactual ? "1" : "0"},
        el("td", {text: r.name}),
        el("td", {}, el("span", {class: "swatch", style: `background:${colour(a.style)}`}), a.style),
        el("td", {text: a.counterfactual ? "counterfactual" : "factual"}),
        el("td", {class: "failure", text: a.ok ? "ok" : `${a.failure || "failed"}${a.detail ? `: ${a.detail}` : ""}`}),
        ...METRIC_COLUMNS.map(([k, , d]) => numCell(a.metrics[k], d, k)),
        el("td", {class: "raw"}, el("code", {text: (a.raw || "").slice(0, 400)})));
      body.append(tr);
    }
    if (r.disagreement !== null && r.disagreement !== undefined) {
      body.append(el("tr", {class: "disagreement-row", "data-run": r.run},
        el("td", {colspan: 4 + METRIC_COLUMNS.length + 1},
           `${r.name}: command disagreement on this state `,
           el("span", {class: "disagreement", "data-value": r.disagreement, text: `${fmt(100 * r.disagreement, 1)} %`}))));
    }
  }
  box.append(el("table", {id: "answers-table"}, el("thead", {}, head), body));
}

// ---------------------------------------------------------------- runs
async function loadRuns() {
  const box = document.getElementById("runs");
  box.replaceChildren();
  const runs = S.info.folders.filter((f) => f.kind === "evaluation run");
  if (runs.length === 0) box.append(el("p", {text: "No evaluation run on the command line."}));
  for (const f of runs) {
    const run = await api(`/api/run/${f.id}`);
    S.runs[f.id] = run;
    box.append(renderRun(run));
  }
}
const LIMIT = 25;
function renderRun(run) {
  const div = el("details", {class: "run", "data-run": run.id, id: `run-${run.id}`, open: true});
  div.append(el("summary", {}, el("h2", {text: `${run.name} — ${run.model} (split ${run.split})`})));
  const reports = el("details", {class: "report-tables", open: true}, el("summary", {text: "report.md tables"}));
  if (!run.evaluated) div.append(el("p", {class: "note", text: "no metrics.json yet: the run is not evaluated (or still going)"}));
  for (const p of run.problems) div.append(el("p", {class: "problem", text: p}));
  for (const t of run.tables) {
    const rows = t.rows.map((r) => el("tr", {}, ...r.map((c) => c.value === null
      ? el("td", {text: c.text}) : el("td", {class: "num", "data-value": c.value, text: c.text}))));
    add(reports, el("h3", {text: t.title}), t.caption ? el("p", {class: "caption", text: t.caption}) : null,
        sortableTable(t.headers, rows, "report"));
  }
  // per-sample table
  const cols = [{label: "sample", key: "id"}, {label: "style", key: "style"}, {label: "failure", key: "failure"},
                ...METRIC_COLUMNS.map(([k, h]) => ({label: h, key: k})), {label: "cmd. disagreement (%)", key: "disagreement"}];
  const rows = run.samples.map((s) => {
    const tr = el("tr", {class: "sample-row", "data-id": s.id, "data-failed": s.failure ? "1" : "0", onclick: () => goToSample(s.id)},
      el("td", {text: s.id}), el("td", {text: s.style || ""}), el("td", {text: s.failure || ""}),
      ...METRIC_COLUMNS.map(([k, , d]) => numCell(s[k], d, k)),
      el("td", {class: "num", "data-key": "disagreement", "data-value": s.disagreement === null ? "" : s.disagreement,
                text: s.disagreement === null ? "–" : fmt(100 * s.disagreement, 1)}));
    return tr;
  });
  const adeCol = cols.findIndex((c) => c.key === "ade");
  const disCol = cols.findIndex((c) => c.key === "disagreement");
  const table = sortableTable(cols, rows, "samples");
  // worst by ADE: failed answers first (they have no ADE and are worse than any), then ADE down
  const worstAde = () => table.sortWith((a, b) => {
    const fa = a.dataset.failed === "1", fb = b.dataset.failed === "1";
    if (fa !== fb) return fa ? -1 : 1;
    const x = a.children[adeCol].dataset.value, y = b.children[adeCol].dataset.value;
    return (y === "" ? -1 : Number(y)) - (x === "" ? -1 : Number(x));
  }, adeCol);
  table.limit = LIMIT;
  worstAde();
  const more = el("button", {class: "more", text: `show all ${rows.length}`, onclick: () => { table.limit = 0; table.render(); more.remove(); }});
  add(div, el("h3", {text: `Samples (${rows.length}) — worst first; click one to open it`}),
      el("div", {class: "buttons"},
         el("button", {class: "worst-ade", text: "worst by ADE (failures first)", onclick: worstAde}),
         el("button", {class: "worst-disagreement", text: "worst by command disagreement", onclick: () => table.sortBy(disCol, "desc")})),
      table, rows.length > LIMIT ? more : null, reports);
  if (run.figures.length) {
    reports.append(el("h3", {text: "Figures"}),
                   el("div", {class: "figures"}, ...run.figures.map((u) => el("a", {href: u, target: "_blank"}, el("img", {src: u, alt: u})))));
  }
  return div;
}
async function goToSample(id) {
  const parts = id.split("@")[0].split("__");  // {scenario}__{problem}__{style}__{step}
  await openScenario(parts.length >= 4 ? parts.slice(0, -3).join("__") : parts[0], id);
}

// ---------------------------------------------------------------- closed loop
async function loadDrives() {
  const box = document.getElementById("drives");
  box.replaceChildren();
  const drives = S.info.folders.filter((f) => f.kind === "drive run");
  if (drives.length === 0) { box.append(el("p", {text: "No drive run on the command line."})); return; }
  for (const f of drives) S.drives[f.id] = await api(`/api/drive/${f.id}`);
  const ids = [...new Set(Object.values(S.drives).flatMap((d) => d.episodes.map((e) => e.id)))].sort();
  const sel = el("select", {id: "episode"}, ...ids.map((id) => el("option", {value: id, text: id})));
  sel.addEventListener("change", () => openEpisode(sel.value));
  const slider = el("input", {id: "tick", type: "range", min: 0, max: 0, value: 0});
  slider.addEventListener("input", () => { S.tick = Number(slider.value); renderTick(); });
  const play = el("button", {id: "play", text: "▶ play", onclick: togglePlay});
  box.append(el("div", {class: "controls"}, el("label", {}, "episode ", sel), play,
                el("label", {class: "slider"}, "tick ", slider, el("span", {id: "tick-label"}))),
             el("div", {id: "episode-panels"}));
  for (const d of Object.values(S.drives)) {
    const rows = d.episodes.map((e) => el("tr", {class: "episode-row", "data-id": e.id, onclick: () => openEpisode(e.id)},
      el("td", {text: e.id}), el("td", {text: e.style || ""}), el("td", {class: "end-reason", text: e.end_reason || ""}),
      numCell(e.progress_m, 1, "progress_m"), numCell(e.seconds_driven, 1, "seconds_driven"), numCell(e.failed_ticks, 0, "failed_ticks")));
    const div = el("details", {class: "drive", "data-drive": d.id, open: true});
    div.append(el("summary", {}, el("h2", {text: `${d.name} — ${d.model}`})));
    for (const p of d.problems) div.append(el("p", {class: "problem", text: p}));
    for (const t of d.tables) {
      const trs = t.rows.map((r) => el("tr", {}, ...r.map((c) => c.value === null
        ? el("td", {text: c.text}) : el("td", {class: "num", "data-value": c.value, text: c.text}))));
      div.append(el("h3", {text: t.title}), sortableTable(t.headers, trs, "report"));
    }
    div.append(el("h3", {text: `Episodes (${rows.length})`}),
               sortableTable(["episode", "style", "end reason", "progress (m)", "driven (s)", "failed ticks"], rows, "episodes"));
    box.append(div);
  }
  if (ids.length) await openEpisode(ids[0], true);
}
async function openEpisode(id, quiet) {
  const token = (S.episodeToken = (S.episodeToken || 0) + 1);
  S.episodeId = id;
  document.getElementById("episode").value = id;
  if (!quiet) { setHash("episode", id); showTab("drive"); }
  const built = [];
  let maxTicks = 0;
  for (const d of Object.values(S.drives)) {
    if (!d.episodes.some((e) => e.id === id)) continue;
    const key = `${d.id}/${id}`;
    const ep = S.episodes[key] || (S.episodes[key] = await api(`/api/episode/${d.id}/${encodeURIComponent(id)}`));
    maxTicks = Math.max(maxTicks, ep.ticks.length);
    built.push(el("div", {class: "episode-panel", "data-drive": d.id},
      el("h3", {text: `${d.name} — ${ep.model || d.model}`}),
      el("p", {class: "episode-end"}, "end reason: ", el("b", {class: "end-reason", text: ep.end_reason || "–"}),
         ep.collision ? ` · collision ${ep.collision.at_fault ? "(at fault)" : ""}` : ""),
      el("div", {class: "episode-views"},
         ep.frames ? el("img", {class: "episode-frame", alt: "episode frame"}) : el("p", {text: "no animation"}),
         el("div", {class: "path-box"})),
      el("div", {class: "tick-answer"})));
  }
  if (token !== S.episodeToken) return;  // another episode was chosen meanwhile
  document.getElementById("episode-panels").replaceChildren(...built);
  const slider = document.getElementById("tick");
  slider.max = String(Math.max(0, maxTicks - 1));
  S.tick = 0;
  slider.value = "0";
  renderTick();
}
function renderTick() {
  document.getElementById("tick-label").textContent = `${S.tick + 1}`;
  for (const panel of document.querySelectorAll(".episode-panel")) {
    const ep = S.episodes[`${panel.dataset.drive}/${S.episodeId}`];
    const n = ep.ticks.length;
    const t = Math.min(S.tick, n - 1);
    const img = panel.querySelector(".episode-frame");
    if (img && ep.frames) img.src = `${ep.frame_url}/${Math.min(t, ep.frames - 1)}`;
    panel.querySelector(".path-box").replaceChildren(pathSvg(ep, t));
    const tick = ep.ticks[t] || {};
    const box = panel.querySelector(".tick-answer");
    box.replaceChildren();
    add(box,
      el("div", {class: "tick-line", "data-tick": t},
         `tick ${t + 1}/${n} · step ${tick.step ?? "–"} · `,
         el("b", {class: tick.ok ? "ok" : "failed", text: tick.ok ? "answer ok" : `failed: ${tick.failure || ""}`}),
         tick.seconds !== undefined ? ` · ${fmt(tick.seconds, 3)} s` : ""),
      tick.answer ? el("pre", {class: "tick-raw", text: tick.answer}) : (tick.raw ? el("pre", {class: "tick-raw", text: tick.raw}) : null),
      tick.detail ? el("p", {class: "tick-detail", text: tick.detail}) : null);
  }
}
function pathSvg(ep, t) {
  const tr = ep.trajectory || [];
  const svg = svgEl("svg", {class: "path", viewBox: "0 0 300 300"});
  if (tr.length === 0) return svg;
  const xs = tr.map((r) => r[1]), ys = tr.map((r) => r[2]);
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const span = Math.max(x1 - x0, y1 - y0, 1), pad = 15, sc = (300 - 2 * pad) / span;
  const px = (r) => [pad + (r[1] - x0) * sc, 300 - pad - (r[2] - y0) * sc];
  const all = tr.map((r) => px(r).join(",")).join(" ");
  svg.append(svgEl("polyline", {class: "path-all", points: all, fill: "none", stroke: "#ccc", "stroke-width": 2}));
  const stepNow = (ep.ticks[t] || {}).step;
  const upto = stepNow === undefined ? tr.length : tr.filter((r) => r[0] <= stepNow).length;
  const done = tr.slice(0, Math.max(1, upto));
  svg.append(svgEl("polyline", {class: "path-driven", points: done.map((r) => px(r).join(",")).join(" "),
                                fill: "none", stroke: "#961414", "stroke-width": 3}));
  const [cx, cy] = px(done[done.length - 1]);
  svg.append(svgEl("circle", {class: "ego", cx, cy, r: 5, fill: "#1e88e5"}));
  return svg;
}
function togglePlay() {
  const btn = document.getElementById("play");
  if (S.playing) { clearInterval(S.playing); S.playing = null; btn.textContent = "▶ play"; return; }
  btn.textContent = "❚❚ pause";
  S.playing = setInterval(() => {
    const slider = document.getElementById("tick");
    if (S.tick >= Number(slider.max)) { togglePlay(); return; }
    S.tick += 1;
    slider.value = String(S.tick);
    renderTick();
  }, 500);
}
async function renderScenarioEpisodes(sid) {
  // closed-loop episodes of this scenario, as links into the closed-loop tab
  let box = document.getElementById("scenario-episodes");
  if (!box) {
    box = el("div", {id: "scenario-episodes"});
    document.getElementById("scenario-body").append(box);
  }
  box.replaceChildren();
  const eps = (S.scenario.episodes || []).map((e) => [S.drives[e.drive] || {name: e.drive}, e]);
  if (eps.length === 0) return;
  box.append(el("h3", {text: "Closed-loop episodes"}),
             el("ul", {}, ...eps.map(([d, e]) => el("li", {}, el("a", {href: "#", class: "episode-link", "data-id": e.id,
               onclick: (ev) => { ev.preventDefault(); openEpisode(e.id); }}, `${d.name}: ${e.id} (${e.end_reason || "–"})`)))));
}

// ---------------------------------------------------------------- start
async function start() {
  for (const b of document.querySelectorAll("#tabs button")) b.addEventListener("click", () => showTab(b.dataset.tab));
  const m = location.hash.match(/^#(sample|scenario|run|episode)=(.*)$/);
  S.info = await api("/api/folders");
  renderFolders();
  const list = await api("/api/scenarios");
  S.scenarios = list.scenarios;
  renderProblems([...S.info.problems, ...list.problems]);
  renderScenarioList();
  await loadRuns();
  await loadDrives();
  if (m) {
    const v = decodeURIComponent(m[2]);
    if (m[1] === "sample") await goToSample(v);
    else if (m[1] === "scenario") await openScenario(v);
    else if (m[1] === "run") { showTab("runs"); document.getElementById(`run-${v}`)?.scrollIntoView(); }
    else if (m[1] === "episode") await openEpisode(v);
  } else if (S.scenarios.length) {
    await openScenario(S.scenarios[0].id);
  }
  document.body.dataset.ready = "1";
}
start().catch((e) => { renderProblems([`the page failed: ${e.message}`]); document.body.dataset.ready = "error"; });
