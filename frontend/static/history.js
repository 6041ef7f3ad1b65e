/* A module's history: its published versions (GET /modules/{id}/calibration/history), its
 * sessions (GET /sessions?module_id=) and the drift of its daily checks against the module's
 * threshold (viz.figures.drift_chart). */
"use strict";

(async function () {
  const MID = document.getElementById("history").dataset.moduleId;
  const enc = encodeURIComponent(MID);
  try {
    await requireUser();
    const [history, sessions, status] = await Promise.all([
      api(`/modules/${enc}/calibration/history`).catch((e) => (e.status === 404 ? [] : Promise.reject(e))),
      api(`/sessions?module_id=${enc}`),
      api(`/modules/${enc}/status`).catch(() => ({})),
    ]);
    if (status.name) document.getElementById("module-name").textContent = status.name;
    const versions = Array.isArray(history) ? history : history.versions || history.items || [];
    const vbody = document.querySelector("#versions tbody");
    vbody.replaceChildren(...versions.map((v) => el("tr", { dataset: { version: v.version } },
      el("td", {}, `v${v.version}`), el("td", {}, fmtTime(v.published_at)), el("td", {}, v.published_by || v.created_by || "–"),
      el("td", {}, v.session_id != null ? el("a", { href: `/sessions/${v.session_id}` }, `session ${v.session_id}`) : "–"))));
    if (!versions.length) vbody.append(el("tr", {}, el("td", { colspan: 4, class: "muted" }, "No version published yet.")));

    const list = Array.isArray(sessions) ? sessions : sessions.sessions || sessions.items || [];
    const sbody = document.querySelector("#sessions tbody");
    sbody.replaceChildren(...list.map((s) => el("tr", {},
      el("td", {}, el("a", { href: `/sessions/${s.id}` }, `session ${s.id}`)), el("td", {}, s.kind), el("td", {}, s.state),
      el("td", {}, fmtTime(s.created_at)), el("td", {}, s.created_by || "–"), el("td", {}, fmtMM(mmOf(s, "drift"))))));

    // The drift chart: every daily check that measured a drift, oldest first.
    const checks = (status.daily_checks || list.filter((s) => s.kind === "daily" && mmOf(s, "drift") != null))
      .map((s) => ({ at: s.at || s.finished_at || s.created_at, drift: mmOf(s, "drift") }))
      .filter((c) => c.drift != null).sort((a, b) => String(a.at).localeCompare(String(b.at)));
    const threshold = mmOf(status, "drift_threshold") ?? mmOf(status.last_daily || {}, "threshold") ?? mmOf(status, "threshold");
    const note = document.getElementById("drift-note");
    if (checks.length && threshold != null) {
      await drawFigure("drift-plot", await figure("drift_chart", {
        dates: checks.map((c) => c.at), drift: checks.map((c) => c.drift), threshold, unit: "mm",
      }));
      note.textContent = `${checks.length} daily checks; above ${fmtMM(threshold, 1)} a full calibration is due.`;
    } else {
      note.textContent = checks.length ? "The module has no drift threshold set." : "No daily check has been run on this module yet.";
    }
    document.body.dataset.loaded = "1";
  } catch (e) {
    if (e.status !== 401) toast(e.message, "error", 10000);
  }
})();
