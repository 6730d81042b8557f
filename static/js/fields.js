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
  condition: (s) => num(s.condition_number),
  timing: (s) => {
    const t = s.timing ?? {};
    return {
      rateHz: num(t.rate_hz),
      periodP50: num(t.period_ms_p50),
      periodP99: num(t.period_ms_p99),
      periodMax: num(t.period_ms_max),
      latenessP50: num(t.lateness_ms_p50),
      latenessP99: num(t.lateness_ms_p99),
      latenessMax: num(t.lateness_ms_max),
      computeP50: num(t.compute_ms_p50),
      computeP99: num(t.compute_ms_p99),
      computeMax: num(t.compute_ms_max),
      overruns: num(t.overruns),
    };
  },
};

/** Modes in which nothing moves until Reset. */
export const LATCHED_MODES = new Set(["estopped", "fault"]);
