"use strict";
// The mixing station mimic (paper Fig. 1), drawn as SVG from the server's StationView:
// raw-material tanks on top; per glue case its five barrels with throttle valve (fill), level
// detector (mark at the batch set quantity), barrel-empty switch, ball valve (to the case) and
// waste valve, the case with its level and level marks, the agitator, the sequencer's step and
// how much of its timeout is used; the running recipe below, read-only.
(function () {
  const G = window.gluedose = window.gluedose || {};
  const NS = "http://www.w3.org/2000/svg";
  const SHORT = {adhesive: "adhesive", curing_agent: "curing", waterproof_agent: "waterproof",
                 curing_buffer_agent: "buffer", water: "water"};

  function s(tag, attrs, ...children) {
    const e = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "testid") e.setAttribute("data-testid", v);
      else if (k === "text") e.textContent = v;
      else e.setAttribute(k, v === true ? "" : v);
    }
    for (const c of children) if (c) e.append(c);
    return e;
  }

  function frac(v, cap) { return cap > 0 && Number.isFinite(v) ? Math.max(0, Math.min(1, v / cap)) : 0; }

  // a vessel: outline, fill to `f` of its height, optional marks (fractions) and a label
  function vessel(x, y, w, h, f, cls, marks, testid) {
    const g = s("g", {class: "vessel " + cls, testid: testid});
    g.append(s("rect", {x, y, width: w, height: h, class: "outline"}));
    g.append(s("rect", {x: x + 1, y: y + h - f * h, width: w - 2, height: f * h, class: "fill"}));
    for (const [m, mc] of marks || []) {
      const yy = y + h - frac(m, 1) * h;
      g.append(s("line", {x1: x - 3, x2: x + w + 3, y1: yy, y2: yy, class: "mark " + mc}));
    }
    return g;
  }

  // a valve: bow-tie, open = filled
  function valve(x, y, open, testid, label) {
    return s("g", {class: "valve " + (open ? "open" : "closed"), testid: testid, "data-open": open ? "1" : "0"},
      s("title", {text: label + (open ? " open" : " closed")}),
      s("path", {d: `M${x - 6},${y - 4} L${x + 6},${y + 4} L${x + 6},${y - 4} L${x - 6},${y + 4} Z`}));
  }

  G.drawStation = function (box, st) {
    if (!st) {
      box.replaceChildren(G.el("p", {class: "muted", testid: "station-none"},
        "This runtime runs no mixing station (the line program shows it here)."));
      return;
    }
    const nTanks = st.tanks.length;
    const caseW = 300, W = Math.max(nTanks * 70 + 20, st.cases.length * (caseW + 20) + 20), H = 330;
    const svg = s("svg", {viewBox: `0 0 ${W} ${H}`, class: "mimic", role: "img",
                          "aria-label": "mixing station"});
    // tanks
    st.tanks.forEach((t, i) => {
      const x = 14 + i * 70, f = frac(t.mass, t.capacity);
      const low = t.mass <= t.low, empty = t.mass <= t.empty;
      svg.append(vessel(x, 14, 44, 46, f, "tank" + (empty ? " empty" : low ? " low" : ""),
        [[t.low / t.capacity, "low"]], "tank-" + t.material));
      svg.append(s("text", {x: x + 22, y: 72, class: "lbl", text: SHORT[t.material] || t.material}));
      svg.append(s("text", {x: x + 22, y: 84, class: "val", text: Math.round(t.mass) + " kg"}));
    });
    st.cases.forEach((c, ci) => {
      const x0 = 10 + ci * (caseW + 20), y0 = 96;
      const g = s("g", {testid: "case-" + c.layer, "data-step": c.step});
      g.append(s("rect", {x: x0, y: y0, width: caseW, height: 226, class: "case-frame"}));
      g.append(s("text", {x: x0 + 6, y: y0 + 14, class: "title", text: c.layer + " glue case"}));
      // barrels
      c.barrels.forEach((b, bi) => {
        const bx = x0 + 12 + bi * 56, by = y0 + 40;
        g.append(valve(bx + 16, by - 10, b.throttle_open, `throttle-${c.layer}-${b.material}`, "throttle valve"));
        g.append(vessel(bx, by, 32, 50, frac(b.mass, b.capacity), "barrel" + (b.full ? " full" : ""),
          [[b.setpoint / b.capacity, "detector" + (b.full ? " tripped" : "")]],
          `barrel-${c.layer}-${b.material}`));
        g.append(valve(bx + 16, by + 60, b.ball_open, `ball-${c.layer}-${b.material}`, "ball valve"));
        if (b.waste_open) g.append(s("text", {x: bx + 30, y: by + 64, class: "warn", text: "W"}));
        g.append(s("text", {x: bx + 16, y: by + 78, class: "lbl", text: SHORT[b.material] || b.material}));
        g.append(s("text", {x: bx + 16, y: by + 89, class: "val",
          text: b.mass.toFixed(0) + "/" + b.setpoint.toFixed(0)}));
      });
      // the case
      const cx = x0 + 90, cy = y0 + 140, ch = 62, cw = 120;
      g.append(vessel(cx, cy, cw, ch, frac(c.level, c.capacity), "glue-case",
        [[c.low_low / c.capacity, "lowlow"], [c.low / c.capacity, "low"], [c.high / c.capacity, "high"]],
        "case-level-" + c.layer));
      g.append(s("text", {x: cx + cw / 2, y: cy + ch / 2 + 4, class: "val big",
        testid: "case-mass-" + c.layer, text: Math.round(c.level) + " kg"}));
      // agitator
      g.append(s("g", {class: "agitator " + (c.agitator ? "on" : "off"), testid: "agitator-" + c.layer,
                       "data-on": c.agitator ? "1" : "0"},
        s("title", {text: "agitator " + (c.agitator ? "on" : "off")}),
        s("circle", {cx: cx + cw + 22, cy: cy + 20, r: 10}),
        s("path", {d: `M${cx + cw + 14},${cy + 20} h16 M${cx + cw + 22},${cy + 12} v16`})));
      // sequencer step and timeout
      const used = (c.step_timeout && c.step_timeout > 0) ? Math.min(1, c.t_step / c.step_timeout) : 0;
      const stepText = c.step.toUpperCase() + " " + Math.round(c.t_step) + " s" +
        (c.step_timeout ? " / " + Math.round(c.step_timeout) + " s" : "");
      g.append(s("text", {x: x0 + 6, y: y0 + 160, class: "step step-" + c.step,
                          testid: "step-" + c.layer, text: stepText}));
      g.append(s("rect", {x: x0 + 6, y: y0 + 166, width: 70, height: 6, class: "bar-bg"}));
      g.append(s("rect", {x: x0 + 6, y: y0 + 166, width: 70 * used, height: 6,
                          class: "bar" + (used > 0.8 ? " near" : "")}));
      g.append(s("text", {x: x0 + 6, y: y0 + 190, class: "val left",
                          text: "batches " + c.batches_completed}));
      svg.append(g);
    });
    const recipes = G.el("table", {class: "recipes", testid: "recipes"},
      G.el("thead", {}, G.el("tr", {}, G.el("th", {}, "recipe [%]"),
        ...st.cases.map((c) => G.el("th", {}, c.layer)))),
      G.el("tbody", {}, ...Object.keys((st.cases[0] || {recipe: {}}).recipe).map((m) => G.el("tr", {},
        G.el("th", {}, m), ...st.cases.map((c) => G.el("td", {testid: `recipe-${c.layer}-${m}`},
          G.fmt(c.recipe[m], 2)))))));
    box.replaceChildren(svg, recipes);
  };
})();
