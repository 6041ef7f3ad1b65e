/* The hand-eye session page (api/handeye_pages.py): live overlay, gathering, refusals,
 * frame-by-frame review, solve and report. Everything through the API. */
"use strict";

const HE = { sid: Number(document.getElementById("handeye").dataset.sessionId), samples: [], at: 0 };
const heApi = (path, opts) => api(`/sessions/${HE.sid}${path}`, opts);

async function heWaitJob(jobId, line) {
  for (;;) {
    const job = await api(`/jobs/${jobId}`);
    line.textContent = `${job.state}: ${job.message || ""} (${Math.round(100 * (job.progress || 0))} %)`;
    if (!["queued", "running"].includes(job.state)) return job;
    await new Promise((r) => setTimeout(r, 500));
  }
}

function heLive() {
  const img = document.getElementById("he-live");
  const on = document.getElementById("he-live-on");
  const next = () => setTimeout(() => {
    if (on.checked) img.src = `${API}/sessions/${HE.sid}/handeye/live.jpg?t=${Date.now()}`;
    else next();
  }, 150);
  img.addEventListener("load", next);
  img.addEventListener("error", next);
  img.src = `${API}/sessions/${HE.sid}/handeye/live.jpg?t=${Date.now()}`;
  setInterval(async () => {
    if (!on.checked) return;
    try {
      const live = await heApi("/handeye/live.json");
      document.getElementById("he-live-numbers").textContent = live.found
        ? `measured to as-built ${fmtMM(mmOf(live, "distance_before"))}, to updated ${fmtMM(mmOf(live, "distance_after"))}`
        : `no ball: ${live.reason}`;
    } catch (e) { document.getElementById("he-live-numbers").textContent = e.message; }
  }, 2000);
}

async function heRefused() {
  const rows = await heApi("/handeye/refused");
  const body = document.querySelector("#he-refused tbody");
  body.replaceChildren(...rows.slice(-50).reverse().map((r) => el("tr", {},
    el("td", {}, new Date(1000 * r.t).toLocaleTimeString()), el("td", {}, r.config_id || r.source),
    el("td", {}, r.reason))));
}

function heDraw(view) {
  const canvas = document.getElementById("he-review");
  const ctx = canvas.getContext("2d");
  const [w, h] = view.image_size;
  const half = canvas.width / 2, s = half / w;
  canvas.height = Math.round(h * s);
  ctx.fillStyle = "#222"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const dot = (p, dx, colour) => {
    if (!p) return;
    ctx.strokeStyle = colour; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(dx + p[0] * s, p[1] * s, 6, 0, 2 * Math.PI); ctx.stroke();
  };
  const line = (a, b, dx) => {
    if (!a || !b) return;
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(dx + a[0] * s, a[1] * s); ctx.lineTo(dx + b[0] * s, b[1] * s); ctx.stroke();
  };
  const L = view.pixels.left, R = view.pixels.right;
  line(L.measured, L.before, 0); dot(L.before, 0, "#33f"); dot(L.measured, 0, "#f33");
  line(R.measured, R.after, half); dot(R.after, half, "#3c3"); dot(R.measured, half, "#f33");
}

async function heShow() {
  HE.samples = await heApi("/handeye/samples");
  const frame = document.getElementById("he-frame");
  if (!HE.samples.length) { frame.textContent = "no samples yet"; return; }
  HE.at = Math.max(0, Math.min(HE.at, HE.samples.length - 1));
  const c = HE.samples[HE.at];
  const view = await heApi(`/handeye/samples/${c.seq}`);
  frame.textContent = `sample ${HE.at + 1} of ${HE.samples.length} (seq ${c.seq}, ${view.config_id || view.source})`;
  heDraw(view);
  document.getElementById("he-review-numbers").textContent =
    `as-built ${fmtMM(mmOf(view, "distance_before"))}, updated ${fmtMM(mmOf(view, "distance_after"))}` +
    (view.dropped ? ` — dropped: ${view.dropped}` : "");
}

async function heResult() {
  const step = await heApi("/steps/solve");
  const doc = step.result;
  if (!doc) { document.getElementById("he-summary").textContent = `step ${step.state} ${step.message || ""}`; return; }
  const rows = doc.per_configuration;
  const ids = rows.map((r) => r.id);
  const train = rows.map((r) => (r.set === "train" ? 1000 * r.after_m : null));
  const held = rows.map((r) => (r.set === "heldout" ? 1000 * r.after_m : null));
  await drawFigure("he-plot", await figure("train_vs_heldout", { ids, train_err: train, heldout_err: held }));
  document.getElementById("he-summary").textContent =
    `train RMS ${fmtMM(1000 * doc.train.rms_before_m)} -> ${fmtMM(1000 * doc.train.rms_after_m)}; ` +
    `held out ${fmtMM(1000 * doc.heldout.rms_before_m)} -> ${fmtMM(1000 * doc.heldout.rms_after_m)} (${doc.variant})`;
  document.querySelector("#he-params tbody").replaceChildren(...doc.parameters.map((p) => el("tr", {},
    el("td", {}, p.name), el("td", {}, fixed(p.nominal, 5)), el("td", {}, fixed(p.estimate, 5)),
    el("td", {}, fixed(p.std, 6)))));
  document.getElementById("he-unidentifiable").textContent = doc.unidentifiable.length
    ? `Not identifiable (held at their start values: ball positions cannot determine them): ${doc.unidentifiable.join(", ")}` : "";
}

async function heMain() {
  await requireUser();
  const session = await api(`/sessions/${HE.sid}`);
  document.getElementById("he-title").textContent = `${session.title}: module ${session.module_id}`;
  document.getElementById("he-state").textContent = `session ${session.id}, ${session.state}` +
    session.steps.map((s) => `; ${s.name} ${s.state}`).join("");
  heLive();
  const progress = document.getElementById("he-progress");
  const on = (id, fn) => { const b = document.getElementById(id); if (b) b.addEventListener("click", () => fn(b)); };
  on("he-run", (b) => act(b, async () => {
    const body = {};
    const source = document.getElementById("he-source").value;
    if (source) body.source = source;
    const n = Number(document.getElementById("he-n").value); if (n) body.n = n;
    const from = Number(document.getElementById("he-from").value); if (from) body.session_id = from;
    const file = document.getElementById("he-file").files[0];
    if (source === "set" && file) body.document = JSON.parse(await file.text());
    const run = await heApi("/handeye/configurations/run", { method: "POST", json: body });
    await heWaitJob(run.job_id, progress); await heRefused(); await heShow();
  }));
  on("he-log", (b) => act(b, async () => { await heApi("/handeye/observe", { method: "POST" }); await heShow(); }, "logged")
    .catch(() => heRefused()));
  on("he-operator", (b) => act(b, async () => {
    const run = await heApi("/handeye/operator/run", { method: "POST", json: { n: 20 } });
    await heWaitJob(run.job_id, progress); await heRefused(); await heShow();
  }));
  on("he-prev", () => { HE.at -= 1; heShow(); });
  on("he-next", () => { HE.at += 1; heShow(); });
  on("he-drop", (b) => act(b, async () => {
    const reason = document.getElementById("he-reason").value.trim();
    if (!reason) throw new Error("say why the sample is dropped");
    await heApi(`/steps/gather/captures/${HE.samples[HE.at].seq}?reason=${encodeURIComponent(reason)}`, { method: "DELETE" });
    await heShow();
  }, "dropped"));
  on("he-remeasure", (b) => act(b, async () => {
    await heApi(`/handeye/samples/${HE.samples[HE.at].seq}/remeasure`, { method: "POST" }); await heShow();
  }, "re-measured"));
  on("he-solve", (b) => act(b, async () => {
    await heApi("/steps/gather/solve", { method: "POST" });
    const job = await heApi("/steps/solve/solve", { method: "POST" });
    if (job.job_id) await heWaitJob(job.job_id, progress);
    await heResult();
  }));
  on("he-publish", (b) => act(b, () => heApi("/publish", { method: "POST" }), "published"));
  document.getElementById("he-save").addEventListener("click", async (e) => {
    e.preventDefault();
    const doc = await heApi("/handeye/configurations");
    const a = el("a", { href: URL.createObjectURL(new Blob([JSON.stringify(doc, null, 2)], { type: "application/json" })),
      download: `configurations-session-${HE.sid}.json` });
    a.click();
  });
  await Promise.all([heRefused(), heShow(), heResult()]);
}

heMain();
