// Run objects (GET /api/runs/{id}) and following one until it ends.

import { api } from "./api.js";

export const FINISHED = new Set(["done", "failed", "cancelled", "interrupted"]);

export const runFields = {
  id: (r) => r.id ?? r.run_id,
  status: (r) => r.status,
  progress: (r) => (typeof r.progress === "number" ? r.progress : r.progress?.fraction ?? 0),
  step: (r) => r.step ?? r.current_step ?? r.progress?.step ?? "",
  sequence: (r) => r.sequence ?? r.name ?? r.sequence_name ?? "",
  mode: (r) => r.mode ?? "",
  error: (r) => r.error ?? r.message ?? null,
  created: (r) => r.created_at ?? r.queued_at ?? r.started_at ?? null,
  started: (r) => r.started_at ?? null,
  finished: (r) => r.finished_at ?? r.ended_at ?? null,
};

function seconds(t) {
  if (t == null) return null;
  if (typeof t === "number") return t > 1e11 ? t / 1000 : t; // epoch s or ms
  const ms = Date.parse(t);
  return Number.isFinite(ms) ? ms / 1000 : null;
}

export function runDuration(r) {
  const a = seconds(runFields.started(r)), b = seconds(runFields.finished(r));
  if (r.duration_s != null) return r.duration_s;
  return a != null && b != null ? b - a : null;
}

export function runStartedText(r) {
  const t = seconds(runFields.created(r));
  if (t == null) return "—";
  return new Date(t * 1000).toLocaleString(undefined, { hour12: false });
}

/**
 * Poll a run every `intervalMs` until it finishes; `onUpdate(run)` each time.
 * Returns {promise, stop}.
 */
export function followRun(id, onUpdate, intervalMs = 200) {
  let stopped = false;
  let timer = 0;
  const promise = new Promise((resolve, reject) => {
    const poll = async () => {
      if (stopped) return resolve(null);
      try {
        const run = await api.get(`/api/runs/${encodeURIComponent(id)}`);
        if (stopped) return resolve(null);
        onUpdate(run);
        if (FINISHED.has(runFields.status(run))) return resolve(run);
      } catch (err) {
        if (err.status === 404) return reject(err);
      }
      timer = setTimeout(poll, intervalMs);
    };
    poll();
  });
  return { promise, stop: () => { stopped = true; clearTimeout(timer); } };
}
