"""The energy-loss budget of a run: where the mechanical energy went, per channel and section.

Every step's diagnostics carry the power of each non-conservative force at the step's end
state (``power_<channel>`` in ``StepDiagnostics.extra``, from
:meth:`skeleton_exudyn.model.sled.SledModel.power_channels`, the same kernel for both
backends). :class:`EnergyLedger` integrates them over each step by the trapezoidal rule into
cumulative energies (J), logged as run-log columns ``extra_energy_<channel>``, and keeps the
rest of the mechanical-energy balance as the numerical channel:

    numerical = (E_0 - E_n) + W_input - sum of the dissipated channels,

the energy the integrator itself took out (generalized-alpha's damping, the bilateral
constraints' work, the trapezoidal rule's error). Budget keys (``energy_budget`` of the run
result): ``drag``, ``runner_friction`` (Coulomb, longitudinal), ``cornering_slip`` (lateral
slip of the runner ends; ``cornering_slip_front`` / ``_rear`` split it), ``body`` (Coulomb
friction of the body points on the walls), ``contact_damping`` (the damping part of every
compliant normal force, runners and body points), ``frame_damping`` (the frame's torsion),
``numerical``, and ``input`` (the athlete's steering work, energy put in).

Sections (``energy_budget_sections``): each curve ``C<n>`` from its entry to its exit and
each straight between, ``S<n>-<n+1>`` (``S0-1`` before curve 1, ``S<N>-F`` after the last
curve), from the track's timing points "C<n> in" / "C<n> out"; a step counts in the section
of the centre of mass's station at its midpoint.

Equivalent time lost (``energy_time_lost``, per channel; ``energy_time_lost_sections``, per
section where the energy was lost): a first-order estimate of how much earlier the run would
have ended without that loss. Linearised about the run, an energy deficit dE taken at path
position x_i is carried to the end and shrinks only through the drag it saves, over the
length m / (2 k) (k = rho(z) C_D A / 2 from the logged drag power, k = P_drag / v^3; about
2 km at Park City): dw(x) = dE / m exp(-int 2 k / m dx), and time lost = int dw / v^3 dx =
dE / m sum_j exp(-(L_j - L_i)) dt_j / v_j^2 from the step of the loss to the end. Checked
on the Park City descent: without runner friction the run ends 1.56 s earlier; the estimate
says 2.03 s (the line and the cornering losses change too). Second-order effects (a faster
sled's other losses) are not in it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from skeleton_exudyn.model.layout import POWER_CHANNELS

# budget key -> the power channels it sums
BUDGET = {
    "drag": ("drag",),
    "runner_friction": ("runner_friction",),
    "cornering_slip": ("cornering_front", "cornering_rear"),
    "cornering_slip_front": ("cornering_front",),
    "cornering_slip_rear": ("cornering_rear",),
    "body": ("body_friction",),
    "contact_damping": ("damping_runners", "damping_body"),
    "frame_damping": ("frame_damping",),
}
# every channel but the athlete's input (work put in, not dissipated)
DISSIPATIVE = tuple(c for c in POWER_CHANNELS if c != "input")
# per-step key names, made once
_POWER_KEYS = tuple((c, f"power_{c}") for c in POWER_CHANNELS)
_ENERGY_KEYS = tuple((c, f"energy_{c}") for c in POWER_CHANNELS)
_WORK_KEYS = tuple((c, f"work_{c}") for c in POWER_CHANNELS)
# the channels that add up to the dissipated total (no double counting of front/rear)
TOTAL_KEYS = (
    "drag",
    "runner_friction",
    "cornering_slip",
    "body",
    "contact_damping",
    "frame_damping",
    "numerical",
)


class EnergyLedger:
    """Cumulative energy per power channel (J), integrated step by step (trapezoidal)."""

    def __init__(self, energy0: float, extra0: dict[str, float]) -> None:
        self.e0 = float(energy0)
        self.total = dict.fromkeys(POWER_CHANNELS, 0.0)
        self._last = self._powers(extra0)

    @staticmethod
    def _powers(extra: dict[str, float]) -> dict[str, float]:
        return {c: float(extra.get(key, 0.0)) for c, key in _POWER_KEYS}

    def add(
        self, dt: float, energy: float, extra: dict[str, float], input_start: float
    ) -> dict[str, float]:
        """Integrate one step of length dt (s) ending at a state with mechanical energy
        ``energy`` (J) and these diagnostics; ``input_start`` is the input power (W) of this
        step's moments at the step's start state (the logged one there belongs to the
        previous step's moments). Returns the log columns ``energy_<channel>`` and
        ``energy_numerical`` (cumulative, J).

        A step the stepper took as substeps (the reference backend's event refinement)
        carries each channel's work over the step, ``work_<channel>`` (J, its quadrature over
        the substeps): used instead of the trapezoid over the step's ends, and taken out of
        ``extra`` (the cumulative columns hold it)."""
        now = self._powers(extra)
        if _WORK_KEYS[0][1] in extra:
            for c, key in _WORK_KEYS:
                self.total[c] += float(extra.pop(key))
        else:
            self._last["input"] = input_start
            for c in POWER_CHANNELS:
                self.total[c] += 0.5 * dt * (self._last[c] + now[c])
        self._last = now
        total = self.total
        out = {key: total[c] for c, key in _ENERGY_KEYS}
        dissipated = sum(self.total[c] for c in DISSIPATIVE)
        out["energy_numerical"] = self.e0 - float(energy) + self.total["input"] - dissipated
        return out


def input_power(state, m_alpha: float, m_hs: float) -> float:
    """Power (W) of the steering moments on a SledState: M_alpha alpha_dot + M_HS w_z'."""
    e0, e1, e2, e3 = np.asarray(state.quat, dtype=float).tolist()
    w0, w1, w2 = np.asarray(state.omega, dtype=float).tolist()
    wz = sum(
        (
            w0 * (2.0 * (e1 * e3 + e0 * e2)),
            w1 * (2.0 * (e2 * e3 - e0 * e1)),
            w2 * (e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3),
        )
    )
    return m_alpha * float(state.alpha_dot) + m_hs * wz


def _columns(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """Cumulative energy per channel (N,) from a log's arrays; None for an older log."""
    cols = {}
    for c in (*POWER_CHANNELS, "numerical"):
        a = arrays.get(f"extra_energy_{c}")
        if a is None:
            return None
        cols[c] = np.nan_to_num(np.asarray(a, dtype=float), nan=0.0)
    return cols


def _budget(cum: dict[str, np.ndarray], i0: int, i1: int) -> dict[str, float]:
    """Budget (J) between rows i0 and i1 of the cumulative columns."""
    d = {c: float(v[i1] - v[i0]) for c, v in cum.items()}
    out = {key: sum(d[c] for c in chans) for key, chans in BUDGET.items()}
    out["numerical"] = d["numerical"]
    out["input"] = d["input"]
    return out


def sections(timing_points) -> list[tuple[str, float, float]]:
    """(name, s_start, s_end) of every curve and straight from the timing points
    ((name, station) pairs with "C<n> in" / "C<n> out")."""
    ins, outs = {}, {}
    for name, st in timing_points:
        parts = str(name).split()
        if len(parts) == 2 and parts[0][:1] == "C" and parts[0][1:].isdigit():
            (ins if parts[1] == "in" else outs if parts[1] == "out" else {})[int(parts[0][1:])] = (
                float(st)
            )
    numbers = sorted(n for n in ins if n in outs)
    out: list[tuple[str, float, float]] = []
    prev_end, prev_n = -np.inf, 0
    for n in numbers:
        if ins[n] > prev_end:
            out.append((f"S{prev_n}-{n}", prev_end, ins[n]))
        out.append((f"C{n}", ins[n], outs[n]))
        prev_end, prev_n = outs[n], n
    out.append((f"S{prev_n}-F" if numbers else "straight", prev_end, np.inf))
    return out


def energy_budget(
    arrays: dict[str, np.ndarray], timing_points, mass: float
) -> dict[str, Any] | None:
    """``energy_budget``, ``energy_budget_sections``, ``energy_time_lost`` (s, first order,
    per channel and per section of the loss, see the module docstring) and ``energy_shares``
    (fraction of the dissipated total per channel) of a run log's arrays; None for a log
    without the columns."""
    cum = _columns(arrays)
    n = len(arrays["t"])
    if cum is None or n < 2:
        return None
    s = np.asarray(arrays["s"], dtype=float)
    t = np.asarray(arrays["t"], dtype=float)
    speed = np.linalg.norm(np.asarray(arrays["vel"], dtype=float), axis=1)
    mid = 0.5 * (s[1:] + s[:-1])
    per_section: dict[str, dict[str, float]] = {}
    lost: dict[str, dict[str, float]] = {}
    carry = _carried_time_weights(arrays, t, speed, mass)
    for name, lo, hi in sections(timing_points):
        steps = np.nonzero((mid >= lo) & (mid < hi))[0]
        if len(steps) == 0:
            continue
        # steps of a section are contiguous for a run going forward; sum their increments
        inc = {c: float(np.sum(np.diff(v)[steps])) for c, v in cum.items()}
        b = {key: sum(inc[c] for c in chans) for key, chans in BUDGET.items()}
        b["numerical"], b["input"] = inc["numerical"], inc["input"]
        per_section[name] = b
        lost[name] = {}
        for key in TOTAL_KEYS:
            chans = BUDGET.get(key, (key,))
            de = sum(np.diff(cum[c])[steps] for c in chans)
            lost[name][key] = float(np.sum(de * carry[steps]))
    total = _budget(cum, 0, n - 1)
    dissipated = sum(total[k] for k in TOTAL_KEYS)
    shares = {k: total[k] / dissipated if dissipated else float("nan") for k in TOTAL_KEYS}
    time_lost = {k: float(sum(sec[k] for sec in lost.values())) for k in TOTAL_KEYS}
    return _finite(
        {
            "energy_budget": total,
            "energy_budget_sections": per_section,
            "energy_shares": shares,
            "energy_dissipated": dissipated,
            "energy_time_lost": time_lost,
            "energy_time_lost_sections": lost,
        }
    )


def _carried_time_weights(
    arrays: dict[str, np.ndarray], t: np.ndarray, speed: np.ndarray, mass: float
) -> np.ndarray:
    """Per step (N-1,): seconds of run time lost per joule taken in that step, carried to the
    end with the drag's relaxation (see the module docstring)."""
    dt = np.diff(t)
    v = 0.5 * (speed[1:] + speed[:-1])
    p_drag = np.asarray(arrays.get("extra_power_drag", np.zeros_like(t)), dtype=float)
    p_drag = 0.5 * (np.nan_to_num(p_drag[1:]) + np.nan_to_num(p_drag[:-1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(v > 0.1, p_drag / np.maximum(v, 0.1) ** 3, 0.0)
        w = np.where(v > 0.1, dt / np.maximum(v, 0.1) ** 2, 0.0)
    lam = np.cumsum(2.0 * k / mass * v * dt)  # path integral of 2 k / m up to each step's end
    lam -= lam[-1]  # keep the exponentials below 1 (only differences matter)
    tail = np.cumsum((np.exp(-lam) * w)[::-1])[::-1]
    return np.exp(lam) * tail / mass


def log_energy_budget(log) -> dict[str, Any] | None:
    """:func:`energy_budget` of a RunLog (timing points and mass from its meta); None for a
    log without the energy columns (written before they existed)."""
    params = log.meta.get("params") or {}
    mass = float(params.get("mass") or 0.0)
    tp = [(str(n), float(st)) for n, st in log.meta.get("timing_points") or []]
    return energy_budget(log.arrays, tp, mass) if mass > 0 else None


def _finite(x: Any) -> Any:
    """NaN/inf to None, recursively (summary.json is written with allow_nan=False)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def budget_difference(a: dict[str, Any] | None, b: dict[str, Any] | None) -> dict[str, Any] | None:
    """Which channel differs between two runs' budgets (B - A, J): per channel over the run,
    and the (section, channel) with the largest difference among the sections both have."""
    if a is None or b is None:
        return None
    ta, tb = a["energy_budget"], b["energy_budget"]
    channels = {k: tb[k] - ta[k] for k in TOTAL_KEYS}
    top = max(channels, key=lambda k: abs(channels[k]))
    largest = None
    sa, sb = a["energy_budget_sections"], b["energy_budget_sections"]
    for name in sa:
        if name not in sb:
            continue
        for k in TOTAL_KEYS:
            d = sb[name][k] - sa[name][k]
            if largest is None or abs(d) > abs(largest["difference"]):
                largest = {"section": name, "channel": k, "difference": d}
    return {
        "channels": channels,
        "dissipated": b["energy_dissipated"] - a["energy_dissipated"],
        "largest_channel": top,
        "largest_in_section": largest,
    }
