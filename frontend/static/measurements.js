/* The marker deviations per dot: a table to type them in (mm on the screen, metres in the
 * API), CSV export (GET .../measurements.csv) and import (PUT .../measurements.csv). */
"use strict";

const Measurements = (() => {
  let path = null, rows = [], editable = false;

  function listOf(doc) {
    if (Array.isArray(doc)) return doc;
    return doc.measurements || doc.dots || doc.items || [];
  }

  function mmInput(value, key, axis) {
    const input = el("input", {
      type: "number", step: "0.1", inputmode: "decimal", "aria-label": `${axis} of dot ${key} (mm)`,
      dataset: { key, axis }, value: value == null ? "" : value.toFixed(2),
    });
    input.addEventListener("input", () => input.closest("tr").classList.add("changed"));
    return input;
  }

  function render() {
    const body = document.querySelector("#measurements tbody");
    body.replaceChildren(...rows.map((m) => {
      const dx = m.dx == null ? null : m.dx * 1000, dy = m.dy == null ? null : m.dy * 1000;
      const cells = editable
        ? [el("td", {}, mmInput(dx, m.key, "dx")), el("td", {}, mmInput(dy, m.key, "dy"))]
        : [el("td", {}, dx == null ? "–" : dx.toFixed(2)), el("td", {}, dy == null ? "–" : dy.toFixed(2))];
      const label = m.label || m.key;
      return el("tr", { dataset: { key: m.key } }, el("td", {}, label), ...cells, el("td", { class: "muted" }, m.source || ""));
    }));
    if (!rows.length) body.append(el("tr", {}, el("td", { colspan: 4, class: "muted" }, "No dots yet: drive the arm to the dots first.")));
  }

  async function load(stepPath, _doc, canEdit) {
    path = stepPath;
    editable = canEdit;
    rows = listOf(await api(`${path}/measurements`));
    render();
  }

  function edited() {
    const out = [];
    document.querySelectorAll("#measurements tbody tr[data-key]").forEach((tr) => {
      const dx = tr.querySelector('input[data-axis="dx"]'), dy = tr.querySelector('input[data-axis="dy"]');
      if (!dx || dx.value === "" || dy.value === "") return;
      out.push({ key: tr.dataset.key, dx: Number(dx.value) / 1000, dy: Number(dy.value) / 1000 });
    });
    return out;
  }

  async function save(button) {
    const measurements = edited();
    await act(button, () => api(`${path}/measurements`, { method: "PUT", json: { measurements } }),
      `${measurements.length} deviations saved.`);
    rows = listOf(await api(`${path}/measurements`));
    render();
  }

  async function exportCsv(button) {
    const res = await act(button, () => api(`${path}/measurements.csv`, { raw: true }));
    const blob = await res.blob();
    const a = el("a", { href: URL.createObjectURL(blob), download: `session-${path.split("/")[2]}-${path.split("/").pop()}-deviations.csv` });
    document.body.append(a);
    a.click();
    a.remove();
  }

  async function importCsv(input) {
    const file = input.files && input.files[0];
    if (!file) return;
    const text = await file.text();
    await act(null, () => api(`${path}/measurements.csv`, { method: "PUT", body: text, headers: { "Content-Type": "text/csv" } }),
      `Imported ${file.name}.`);
    input.value = "";
    rows = listOf(await api(`${path}/measurements`));
    render();
  }

  const wireUp = () => {
    const s = document.getElementById("measurements-save");
    if (s) s.addEventListener("click", (e) => save(e.currentTarget));
    const x = document.getElementById("csv-export");
    if (x) x.addEventListener("click", (e) => exportCsv(e.currentTarget));
    const i = document.getElementById("csv-import");
    if (i) i.addEventListener("change", () => importCsv(i));
  };
  wireUp();
  return { load, save, edited };
})();
