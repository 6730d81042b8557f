// Tests panel: pick a sequence, edit its parameters, run it live or offline, follow its progress,
// then show its headline numbers, charts and downloads; earlier runs listed and reopenable.

import { api, download } from "./api.js";
import { $, el, setText, sci, DASH } from "./dom.js";
import { showErrors, clearErrors } from "./field_errors.js";
import { buildSchemaForm } from "./schema_form.js";
// uPlot (145 kB) is loaded only when a result is first shown, to keep it off the first paint.
const loadCharts = () => import("./charts.js");
import { followRun, runFields, runDuration, runStartedText, FINISHED } from "./runs.js";

const MAX_LISTED_RUNS = 50;

export class TestsPanel {
  constructor() {
    this.form = $("#seq-form");
    this.select = $("#seq-select");
    this.sequences = [];
    this.readParams = () => ({});
    this.follow = null;
    this.charts = [];
    this.shownRunId = null;
    this.select.addEventListener("change", () => this.showSequence());
    $("#run-offline").addEventListener("click", () => this.start("offline"));
    $("#run-live").addEventListener("click", () => this.start("live"));
    $("#run-cancel").addEventListener("click", () => this.cancel());
    for (const [id, file, ext] of [["#dl-json", "result", "json"], ["#dl-csv", "data", "csv"]]) {
      $(id).addEventListener("click", (e) => {
        e.preventDefault();
        if (!this.shownRunId) return;
        download(e.currentTarget.getAttribute("href"), `${file}-${this.shownRunId}.${ext}`)
          .catch((err) => setText($("#run-step"), err.message));
      });
    }
  }

  async load() {
    try {
      const list = await api.get("/api/sequences");
      this.sequences = Array.isArray(list) ? list : list.sequences ?? [];
    } catch (err) {
      setText($("#seq-desc"), `Sequences unavailable: ${err.message}`);
      this.sequences = [];
    }
    this.select.replaceChildren(...this.sequences.map((s) =>
      el("option", { value: s.name }, s.title ? `${s.title} (${s.name})` : s.name)));
    this.showSequence();
    await this.refreshRuns();
  }

  current() {
    return this.sequences.find((s) => s.name === this.select.value);
  }

  showSequence() {
    const seq = this.current();
    clearErrors(this.form);
    if (!seq) {
      $("#seq-params").replaceChildren();
      this.readParams = () => ({});
      return;
    }
    const section = seq.thesis_section ? `Thesis ${seq.thesis_section}. ` : "";
    setText($("#seq-desc"), section + (seq.description ?? ""));
    this.readParams = buildSchemaForm($("#seq-params"), seq.params_schema ?? seq.schema ?? {});
  }

  async start(mode) {
    const seq = this.current();
    if (!seq) return;
    const errors = [];
    const params = this.readParams(errors);
    if (errors.length) { showErrors(this.form, errors); return; }
    clearErrors(this.form);
    let run;
    try {
      run = await api.post(`/api/sequences/${encodeURIComponent(seq.name)}/runs`, { mode, params });
    } catch (err) {
      showErrors(this.form, err.fieldErrors, err.message);
      return;
    }
    this.open(run);
    this.refreshRuns();
  }

  /** Show a run: follow it while it runs, then its result. */
  async open(run) {
    this.follow?.stop();
    const id = runFields.id(run);
    this.shownRunId = id;
    this.clearResult();
    this.showProgress(run);
    if (!FINISHED.has(runFields.status(run))) {
      this.follow = followRun(id, (r) => this.showProgress(r));
      let end;
      try { end = await this.follow.promise; } catch (err) { setText($("#run-step"), err.message); return; }
      if (!end || this.shownRunId !== id) return;
      run = end;
      this.refreshRuns();
    }
    if (runFields.status(run) === "done") await this.showResult(id);
  }

  showProgress(run) {
    const status = runFields.status(run);
    const p = runFields.progress(run);
    const bar = $("#run-bar");
    bar.value = FINISHED.has(status) && status === "done" ? 1 : p;
    setText($("#run-title"), `${runFields.sequence(run)} · ${runFields.mode(run)} · ${status} · ${Math.round(100 * p)} %`);
    const err = runFields.error(run);
    setText($("#run-step"), status === "failed" || status === "interrupted" ? `${status}: ${err ?? "no reason given"}`
      : runFields.step(run) || (status === "queued" ? "Waiting for a worker…" : ""));
    $("#run-cancel").disabled = FINISHED.has(status);
  }

  async cancel() {
    if (!this.shownRunId) return;
    try {
      await api.del(`/api/runs/${encodeURIComponent(this.shownRunId)}`);
    } catch (err) {
      setText($("#run-step"), `Cancel failed: ${err.message}`);
    }
  }

  clearResult() {
    for (const c of this.charts) c.dispose();
    this.charts = [];
    $("#run-charts").replaceChildren();
    $("#run-summary").replaceChildren();
    $("#run-result").hidden = true;
  }

  async showResult(id) {
    let result;
    try {
      result = await api.get(`/api/runs/${encodeURIComponent(id)}/result`);
    } catch (err) {
      setText($("#run-step"), `Result unavailable: ${err.message}`);
      return;
    }
    if (this.shownRunId !== id) return;
    this.clearResult();
    $("#run-result").hidden = false;
    const body = $("#run-summary");
    for (const [k, v] of Object.entries(result.summary ?? {})) body.append(summaryRow(k, v));
    $("#dl-json").href = `/api/runs/${encodeURIComponent(id)}/result`;
    $("#dl-csv").href = `/api/runs/${encodeURIComponent(id)}/data.csv`;
    const box = $("#run-charts");
    const { drawChart } = await loadCharts();
    if (this.shownRunId !== id) return;
    for (const spec of result.charts ?? []) {
      try {
        this.charts.push(drawChart(box, spec, result.series ?? {}));
      } catch (err) {
        box.append(el("p", { class: "msg" }, `Chart "${spec.title}" could not be drawn: ${err.message}`));
      }
    }
  }

  async refreshRuns() {
    let runs;
    try {
      runs = await api.get("/api/runs");
      setText($("#runs-msg"), "");
    } catch (err) {
      setText($("#runs-msg"), `Runs unavailable: ${err.message}`);
      return;
    }
    runs = (Array.isArray(runs) ? runs : runs.runs ?? []).slice(0, MAX_LISTED_RUNS);
    const rows = runs.map((r) => {
      const d = runDuration(r);
      return el("tr", {},
        el("td", { class: "num" }, runStartedText(r)),
        el("td", {}, runFields.sequence(r)),
        el("td", {}, runFields.mode(r)),
        el("td", { class: `run-${runFields.status(r)}` }, runFields.status(r)),
        el("td", { class: "num" }, d != null ? d.toFixed(1) : DASH),
        el("td", {}, el("button", { type: "button", class: "btn btn-small", "aria-label": `Open run ${runFields.id(r)} (${runFields.sequence(r)})`,
          onclick: () => this.open(r) }, "Open")));
    });
    $("#runs-body").replaceChildren(...rows);
    if (!runs.length) setText($("#runs-msg"), "No runs yet.");
  }
}

function summaryRow(name, value) {
  let text;
  if (Array.isArray(value)) text = value.map((v) => (typeof v === "number" ? sci(v) : String(v))).join(", ");
  else if (typeof value === "number") text = sci(value);
  else if (value && typeof value === "object") text = JSON.stringify(value);
  else text = String(value);
  return el("tr", {}, el("th", { scope: "row" }, name), el("td", { class: "num" }, text));
}
