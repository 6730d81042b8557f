// Where each figure lives in a state snapshot (GET /api/state and WS /api/stream share one shape).
// Kept in one place so a renamed field on the server is a one-line change here.

const num = (v) => (typeof v === "number" ? v : null);

function vec(v) {
  if (Array.isArray(v)) return v;
  if (v && typeof v === "object" && "x" in v) return [v.x, v.y, v.z];
  return null;
}

export const snapshotFields = {
  mode: (s) => s.mode,
  joints: (s) => s.joints_deg ?? null,
  counts: (s) => s.encoder_counts ?? null,
  zeroed: (s) => s.encoders_zeroed ?? null,
  tipFk: (s) => vec(s.tool_fk_in),
  tipTracker: (s) => vec(s.tool_tracker_in),
  target: (s) => vec(s.target_in),
  error: (s) => num(s.error_in),
  condition: (s) => num(s.condition_number ?? s.singularity?.condition_number),
  timing: (s) => {
    const t = s.timing ?? s.loop ?? {};
    return {
      rateHz: num(t.rate_hz ?? t.loop_rate_hz ?? s.controller?.loop_rate_hz),
      periodP50: num(t.period_p50_ms),
      periodP99: num(t.period_p99_ms),
      periodMax: num(t.period_max_ms),
      latenessP99: num(t.lateness_p99_ms),
      latenessMax: num(t.lateness_max_ms),
      computeP50: num(t.compute_p50_ms),
      computeP99: num(t.compute_p99_ms),
      overruns: num(t.overruns),
    };
  },
};

/** Modes in which nothing moves until Reset. */
export const LATCHED_MODES = new Set(["estopped", "fault"]);
