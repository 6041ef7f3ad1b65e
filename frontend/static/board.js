/* A module's board card: the board its technicians mount for the intrinsics step (GET
 * /modules/{id}/board) in words and its fields, and for a technician a form to change it (PUT
 * /modules/{id}/board). The kinds, their fields and the ArUco dictionaries come from
 * /ui/boards (workflow.targets); lengths are millimetres in the form and metres in the API.
 * The server judges the board: its 422 message is shown beside the form as it comes. */
"use strict";

// How each kind counts its columns and rows and names its `square`; a kind the server adds
// without words here is shown by its name.
const BOARD_KINDS = {
  checkerboard: { title: "Checkerboard", counts: "inner corners", square: "Square" },
  charuco: { title: "ChArUco", counts: "squares", square: "Square" },
  circles: { title: "Circle grid, symmetric", counts: "circles", square: "Spacing" },
  acircles: { title: "Circle grid, asymmetric", counts: "circles", square: "Spacing" },
  dotgrid: { title: "Grid of dots", counts: "dots", square: "Spacing" },
};
const BOARD_FIELDS = ["cols", "rows", "square", "marker", "dictionary", "dot_radius"]; // form order
const BOARD_LENGTHS = new Set(["square", "marker", "dot_radius"]);
const DEFAULT_DICTIONARY = "DICT_6X6_250"; // CharucoTarget's, for a board that names none yet

function boardKind(kind) { return BOARD_KINDS[kind] || { title: kind, counts: "", square: "Square" }; }

// A field's label; a form's length label says its unit (the facts say it with the value).
function boardLabel(kind, field, form = false) {
  const k = boardKind(kind), counts = k.counts ? ` (${k.counts})` : "", mm = form ? " (mm)" : "";
  return {
    cols: `Columns${counts}`, rows: `Rows${counts}`, square: k.square + mm, marker: "Marker" + mm,
    dictionary: "Dictionary", dot_radius: "Dot radius" + mm,
  }[field] || field;
}

// metres -> the millimetres a technician reads or types, without float noise (0.052 -> "52")
function mmText(m) { return String(Number((m * 1e3).toPrecision(6))); }

function boardFacts(board) {
  const facts = el("dl", { class: "facts", id: "board-fields" },
    el("dt", {}, "Kind"), el("dd", { dataset: { field: "kind" } }, boardKind(board.kind).title));
  for (const f of BOARD_FIELDS.filter((f) => f in board)) {
    const v = board[f];
    const text = v == null ? "not set" : BOARD_LENGTHS.has(f) ? `${mmText(v)} mm` : String(v);
    facts.append(el("dt", {}, boardLabel(board.kind, f)), el("dd", { dataset: { field: f } }, text));
  }
  return facts;
}

function showBoard(card, doc) {
  card.querySelector("#board-words").textContent = doc.words.replace(/^the /, "");
  card.querySelector("#board-fields").replaceWith(boardFacts(doc.board));
  card.querySelector("#board-in-view").textContent = `A view counts when it shows ${doc.in_view}.`;
}

function boardForm(card, moduleId, doc, choices) {
  const current = doc.board;
  const kinds = Object.keys(choices.kinds);
  const kindSelect = el("select", { id: "board-kind", name: "kind" },
    ...kinds.map((k) => el("option", { value: k, selected: k === current.kind }, boardKind(k).title)));
  const inputs = {};
  const rows = BOARD_FIELDS.map((f) => {
    if (f === "dictionary") {
      const chosen = current.dictionary || DEFAULT_DICTIONARY;
      inputs[f] = el("select", { name: f }, ...choices.dictionaries.map((d) => el("option", { value: d, selected: d === chosen }, d)));
    } else {
      const v = current[f];
      inputs[f] = el("input", { type: "number", name: f, min: 0, step: BOARD_LENGTHS.has(f) ? "any" : 1,
        value: v == null ? "" : BOARD_LENGTHS.has(f) ? mmText(v) : v, placeholder: f === "dot_radius" ? "optional" : null });
    }
    return el("label", { class: "board-field", dataset: { field: f } }, el("span", {}, ""), inputs[f]);
  });
  const error = el("div", { id: "board-error", class: "notice error hidden", role: "alert" });
  const save = el("button", { type: "submit", id: "board-save" }, "Save");
  const showKind = () => {
    const kind = kindSelect.value;
    rows.forEach((row) => {
      row.classList.toggle("hidden", !choices.kinds[kind].includes(row.dataset.field));
      row.firstChild.textContent = boardLabel(kind, row.dataset.field, true);
    });
  };
  kindSelect.addEventListener("change", showKind);
  showKind();

  const form = el("form", { id: "board-form", class: "board-form", novalidate: true },
    el("h3", {}, "Change the board"),
    el("label", { class: "board-field" }, el("span", {}, "Kind"), kindSelect), ...rows,
    el("div", { class: "buttons" }, save), error);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    // An empty field is left out: the server names a missing one, or uses its default.
    const body = { kind: kindSelect.value };
    for (const f of choices.kinds[body.kind]) {
      const raw = inputs[f].value.trim();
      if (raw === "") continue;
      body[f] = f === "dictionary" ? raw : BOARD_LENGTHS.has(f) ? Number(raw) / 1e3 : Number(raw);
    }
    save.disabled = true;
    error.classList.add("hidden");
    card.querySelector("#board-note").replaceChildren(); // a former save's notice is not this one's
    try {
      const saved = await api(`/modules/${encodeURIComponent(moduleId)}/board`, { method: "PUT", json: body });
      showBoard(card, saved);
      card.querySelector("#board-note").replaceChildren(el("div", { class: "notice ok", id: "board-saved" },
        `Saved: sessions started from now on use ${saved.words}. Sessions started before keep the board they started with.`));
    } catch (e) {
      if (e.status === 401) return;
      error.textContent = e.message;
      error.classList.remove("hidden");
    } finally {
      save.disabled = false;
    }
  });
  return form;
}

/* Fill the board card `card` of module `moduleId`, whose status (GET /modules/{id}/status) is
 * `status`: a module with a moving head calibrates on the sphere in the hand and has no board. */
async function mountBoardCard(card, moduleId, status) {
  if (status.uses_board === false) {
    card.querySelector("#board-words").textContent = status.board.replace(/^the /, "");
    card.querySelector("#board-in-view").textContent =
      "This module has a moving head: it calibrates on the sphere in the hand and uses no board.";
    card.querySelector("#board-fields").remove();
    return;
  }
  const enc = encodeURIComponent(moduleId);
  const [doc, choices] = await Promise.all([
    api(`/modules/${enc}/board`), canWrite() ? api("/ui/boards") : null]);
  showBoard(card, doc);
  if (choices) card.append(boardForm(card, moduleId, doc, choices));
}
