/* Plots: figure dicts from viz.figures (served by the API's documents or by POST
 * /ui/figures/<name>) drawn with plotly.js. One definition of each figure: the server's. */
"use strict";

const PLOT_CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

/* Draw a figure dict into target (an element or its id); overrides replace layout keys. */
async function drawFigure(target, fig, overrides = {}) {
  const node = typeof target === "string" ? document.getElementById(target) : target;
  if (!node || !fig) return null;
  const layout = { ...(fig.layout || {}), autosize: true, ...overrides };
  await Plotly.react(node, fig.data || [], layout, PLOT_CONFIG);
  node.dataset.rendered = "1";
  return node;
}

/* viz.figures.<name>(**kwargs) from the server, as a figure dict (or its dataclass's dict). */
async function figure(name, kwargs) {
  return api("/ui/figures/" + name, { method: "POST", json: kwargs });
}

/* A titled plot box appended to parent. */
function plotBox(parent, id, title, cls = "plot") {
  const box = el("div", { class: "section" }, title ? el("h3", {}, title) : null, el("div", { id, class: cls }));
  parent.append(box);
  return box.lastChild;
}
