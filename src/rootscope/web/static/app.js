// rootscope serve: the live parts of the pages (no build step, no framework).
"use strict";

const ORDER_COLOURS = { 1: "#7f2704", 2: "#e6550d", 3: "#3182bd", 4: "#31a354" };

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

// ---- sortable tables: click a header to sort by it (numbers as numbers), again to reverse
function makeSortable(table) {
  table.querySelectorAll("th[data-sort]").forEach((th) => {
    th.addEventListener("click", () => {
      const col = Number(th.dataset.sort);
      const body = table.tBodies[0];
      const dir = th.dataset.dir === "asc" ? -1 : 1;
      th.dataset.dir = dir === 1 ? "asc" : "desc";
      const key = (tr) => {
        const t = tr.cells[col] ? tr.cells[col].textContent.trim() : "";
        const n = parseFloat(t.replace(/^p/, ""));
        return isNaN(n) ? t : n;
      };
      const rows = Array.from(body.rows);
      rows.sort((a, b) => {
        const x = key(a), y = key(b);
        return (typeof x === "number" && typeof y === "number" ? x - y : String(x).localeCompare(String(y))) * dir;
      });
      rows.forEach((r) => body.appendChild(r));
    });
  });
}
document.querySelectorAll("table.sortable").forEach(makeSortable);

// ---- jobs: progress by server-sent events
function followJob(row) {
  const id = row.dataset.job;
  const es = new EventSource(`/api/jobs/${id}/events`);
  const show = (j) => {
    row.dataset.status = j.status;
    row.querySelector(".status").textContent = j.status;
    row.querySelector(".stage").textContent = j.stage;
    row.querySelector("progress").value = j.progress;
    row.querySelector(".error").textContent = j.error || "";
    row.querySelector(".warning").textContent = j.warnings || "";
  };
  es.addEventListener("progress", (e) => show(JSON.parse(e.data)));
  es.addEventListener("end", (e) => {
    const j = JSON.parse(e.data);
    show(j);
    es.close();
    if (j.status === "done") {
      row.querySelector(".stage").innerHTML = j.plants.map((p) => `<a class="plant-link" href="/plants/${esc(p)}">${esc(p)}</a>`).join(" ");
      refreshPlants();
    }
  });
}

async function refreshPlants() {
  const table = document.getElementById("plants");
  if (!table) return;
  const plants = await (await fetch("/api/plants")).json();
  const cols = Array.from(table.tHead.rows[0].cells).slice(3, -1).map((c) => c.textContent);
  const fmt = (t) => (t == null || t.value == null ? "" : Number.isInteger(t.value) ? String(t.value) : Number(t.value).toPrecision(4));
  table.tBodies[0].innerHTML = plants.map((p) =>
    `<tr data-plant="${esc(p.id)}"><td><input type="checkbox" class="pick" value="${esc(p.id)}"></td>` +
    `<td><a href="/plants/${esc(p.id)}">${esc(p.id)}</a></td><td>${esc(p.name)}</td>` +
    cols.map((c) => `<td>${fmt(p.traits[c])}</td>`).join("") + `<td>${esc(p.units)}</td></tr>`).join("");
}

document.querySelectorAll("#jobs tr[data-job]").forEach((row) => {
  if (row.dataset.status === "queued" || row.dataset.status === "running") followJob(row);
});

const uploadForm = document.getElementById("upload-form");
if (uploadForm) {
  uploadForm.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const files = document.getElementById("files").files;
    if (!files.length) return;
    const data = new FormData();
    for (const f of files) data.append("files", f, f.name);
    const r = await fetch("/api/upload", { method: "POST", body: data });
    const reply = await r.json();
    const body = document.querySelector("#jobs tbody");
    for (const j of reply.jobs || []) {
      const tr = document.createElement("tr");
      tr.dataset.job = j.job;
      tr.dataset.status = "queued";
      tr.innerHTML = `<td>${esc(j.job)}</td><td>${esc(j.filename)}</td><td class="status">queued</td><td class="stage"></td>` +
        `<td><progress max="1" value="0"></progress></td><td class="error"></td><td class="warning"></td>`;
      body.prepend(tr);
      followJob(tr);
    }
    if (!r.ok) alert(reply.detail || `upload failed (HTTP ${r.status})`);
  });
  document.getElementById("compare").addEventListener("click", () => {
    const ids = Array.from(document.querySelectorAll("input.pick:checked")).map((c) => c.value);
    if (ids.length) location.href = `/compare?ids=${ids.join(",")}`;
  });
}

// ---- the 3D view: the cloud (subsampled) and each root's centre line, by order
async function drawView(div) {
  const v = await (await fetch(`/api/plants/${div.dataset.plant}/view`)).json();
  const traces = [];
  if (v.cloud.length) {
    traces.push({
      type: "scatter3d", mode: "markers", name: `cloud (${v.cloud.length} points shown)`,
      x: v.cloud.map((p) => p[0]), y: v.cloud.map((p) => p[1]), z: v.cloud.map((p) => p[2]),
      marker: { size: 1.5, color: "#9a9a9a", opacity: 0.35 }, hoverinfo: "skip",
    });
  }
  const byOrder = {};
  for (const r of v.roots) {
    const o = Math.min(r.order, 4);
    const t = (byOrder[o] = byOrder[o] || { x: [], y: [], z: [], n: 0 });
    for (const p of r.points) { t.x.push(p[0]); t.y.push(p[1]); t.z.push(p[2]); }
    t.x.push(null); t.y.push(null); t.z.push(null); t.n += 1;
  }
  for (const o of Object.keys(byOrder).sort()) {
    const t = byOrder[o];
    traces.push({ type: "scatter3d", mode: "lines", name: `order ${o}${o === "4" ? "+" : ""} (${t.n})`,
      x: t.x, y: t.y, z: t.z, line: { color: ORDER_COLOURS[o], width: o === "1" ? 6 : 3 } });
  }
  const layout = { margin: { l: 0, r: 0, t: 0, b: 0 }, legend: { x: 0, y: 1 },
    scene: { aspectmode: "data", xaxis: { title: v.units }, yaxis: { title: v.units }, zaxis: { title: v.units } } };
  await Plotly.newPlot(div, traces, layout, { responsive: true, displaylogo: false });
  div.dataset.ready = "1";
}
const view = document.getElementById("view");
if (view && window.Plotly) drawView(view).catch((e) => { view.textContent = `cannot draw the 3D view: ${e}`; });

// ---- chat: the answer streams (server-sent events over a POST), then the verdict and citations
function sseParse(buffer, onEvent) {
  let at;
  while ((at = buffer.indexOf("\n\n")) >= 0) {
    const block = buffer.slice(0, at);
    buffer = buffer.slice(at + 2);
    let event = "message", data = "";
    for (const line of block.split("\n")) {
      if (line.startsWith("event:")) event = line.slice(6).trim();
      else if (line.startsWith("data:")) data += line.slice(5).trim();
    }
    if (data) onEvent(event, JSON.parse(data));
  }
  return buffer;
}

const chat = document.getElementById("chat");
if (chat) {
  document.getElementById("chat-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const question = document.getElementById("question").value.trim();
    if (!question) return;
    const answer = document.getElementById("answer");
    const verdict = document.getElementById("verdict");
    const cites = document.getElementById("citations");
    answer.textContent = "";
    verdict.textContent = "";
    verdict.className = "verdict";
    cites.innerHTML = "";
    chat.dataset.state = "asking";
    chat.dataset.pieces = "0";
    document.querySelectorAll("tr.cited").forEach((tr) => tr.classList.remove("cited"));
    const r = await fetch("/api/chat", {
      method: "POST", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ plants: chat.dataset.plants.split(","), question }),
    });
    if (!r.ok) {
      const e = await r.json().catch(() => ({}));
      verdict.textContent = e.detail || `HTTP ${r.status}`;
      verdict.className = "verdict failed";
      chat.dataset.state = "error";
      return;
    }
    const reader = r.body.getReader();
    const dec = new TextDecoder();
    let buf = "";
    const onEvent = (event, d) => {
      if (event === "start" && d.loading) answer.textContent = "(loading the model...)\n";
      if (event === "text") {
        if (answer.textContent.startsWith("(loading")) answer.textContent = "";
        answer.textContent += d.text;
        chat.dataset.state = "streaming";
        chat.dataset.pieces = String(Number(chat.dataset.pieces || 0) + 1);
      }
      if (event === "error") {
        verdict.textContent = `error: ${d.message}`;
        verdict.className = "verdict failed";
        chat.dataset.state = "error";
      }
      if (event === "done") {
        verdict.className = `verdict ${d.verdict}`;
        verdict.textContent = d.verdict === "passed"
          ? `Verifier: passed${d.retried ? " (on the second try)" : ""}`
          : `Verifier: failed (${d.reasons.join(", ")})`;
        for (const c of d.citations) {
          const li = document.createElement("li");
          li.textContent = c.known ? `${c.plant || ""} ${c.field} = ${c.text}${c.level ? ` (${c.level})` : ""}` : `${c.ref}: not in the evidence`;
          cites.appendChild(li);
          document.querySelectorAll(`#traits tr[data-field="${CSS.escape(c.field)}"]`).forEach((tr) => tr.classList.add("cited"));
        }
        chat.dataset.state = "done";
      }
    };
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf = sseParse(buf + dec.decode(value, { stream: true }), onEvent);
    }
  });
}
