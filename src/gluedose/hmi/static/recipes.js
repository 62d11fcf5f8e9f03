"use strict";
// The recipe editor (engineers): edit a layer's shares, preview (server-validated diff), apply.
(async function () {
  const G = window.gluedose;
  const me = await G.loadMe();
  document.getElementById("top").append(G.header("Recipes"));
  const say = (t, bad) => { const p = document.getElementById("write-result"); p.textContent = t; p.className = "status-line" + (bad ? " error" : ""); };
  const st = (await (await fetch("/api/station", {credentials: "same-origin"})).json()).station;
  const box = document.getElementById("layers");
  if (!st) { box.append(G.el("p", {testid: "station-none"}, "This runtime runs no mixing station.")); return; }
  for (const c of st.cases) {
    const inputs = {};
    const rows = Object.entries(c.recipe).map(([m, v]) => {
      inputs[m] = G.el("input", {testid: `edit-${c.layer}-${m}`, type: "number", step: "any", value: String(v)});
      return G.el("tr", {}, G.el("th", {}, m), G.el("td", {}, G.fmt(v, 2)), G.el("td", {}, inputs[m]));
    });
    const diff = G.el("div", {testid: `diff-${c.layer}`, class: "diff"});
    const apply = G.el("button", {testid: `apply-${c.layer}`, disabled: true}, "Apply");
    let proposal = null;
    const shares = () => Object.fromEntries(Object.entries(inputs).map(([m, i]) => [m, parseFloat(i.value)]));
    const preview = G.el("button", {testid: `preview-${c.layer}`, onclick: async () => {
      apply.disabled = true; proposal = null;
      const r = await G.post("/api/recipe/preview", {layer: c.layer, shares: shares()});
      if (r.status !== 200) { diff.replaceChildren(G.el("p", {class: "error"}, r.body.error || ("refused " + r.status))); return; }
      proposal = r.body;
      if (!r.body.diff.length) { diff.replaceChildren(G.el("p", {}, "no change")); return; }
      diff.replaceChildren(G.el("table", {class: "kv"}, G.el("tbody", {}, ...r.body.diff.map((d) =>
        G.el("tr", {}, G.el("th", {}, d.material), G.el("td", {}, G.fmt(d.old, 2) + " → " + G.fmt(d.new, 2) + " %"))))));
      apply.disabled = false;
    }}, "Preview");
    apply.onclick = async () => {
      if (!proposal) return;
      const r = await G.write(proposal.target, proposal.shares);
      if (r.status === 200 && r.body.ok) { say(c.layer + " recipe applied", false); apply.disabled = true; }
      else say(c.layer + " recipe refused (" + (r.body.code || r.status) + ") " + (r.body.message || r.body.error || ""), true);
    };
    box.append(G.el("section", {class: "layer", testid: `layer-${c.layer}`}, G.el("h2", {}, c.layer),
      G.el("table", {class: "kv"}, G.el("thead", {}, G.el("tr", {}, G.el("th", {}, "material"), G.el("th", {}, "running [%]"), G.el("th", {}, "new [%]"))),
        G.el("tbody", {}, ...rows)), G.el("div", {class: "row"}, preview, apply), diff));
  }
})();
