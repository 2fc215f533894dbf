"""Where every sled, contact and environment parameter comes from (``skeleton params``).

One entry per parameter: the dotted scene field, its unit, a plausible range (or None), its
source (thesis section, public measurement, rule book, or "chosen, see ...") and what it was
tuned to, if anything. :func:`parameter_table` fills in the values a scene resolves to.

Sources cited (full references):

- [thesis] the thesis this product implements, "A Real-time Simulator for the Sport of
  Skeleton", chapter 4.3 (parameter estimation) and 4.3.2 (trial simulations, tuning).
- [radar] L. Poirier and co-workers (University of Calgary), "Experimental analysis of ice
  friction in the sport of bobsleigh", Sports Engineering (2011), "in a controlled
  environment" (horizontal ice and a 6.80 degree ramp, not a sliding track at race speed): sled
  speed by radar gun at 31.25 Hz on level ice and a 6.8 degree slope, a set of two-man
  bobsleigh runners only, speeds 1-10 m/s only: mu = (4.2 +- 0.9) x 10^-3, no speed
  dependence detectable within that range. Race speeds (15-40 m/s), skeleton runners and
  other loads are outside what it measured.
- [tunnel] H. Krabel, "US Skeleton in wind tunnel", Slowtwitch.com (a trade article, not a
  measurement report; A2 Wind Tunnel, Mooresville NC; US team, 60-80 mph): the remark that an
  elite athlete (M. Antoine, 1.88 m, 84 kg) has "about 80 watts of drag" at the cycling test
  speed of 30 mph. The tunnel's air density is not stated; at an assumed rho = 1.2 kg/m^3 it
  gives C_D A = 2 P / (rho v^3) = 0.0553 m^2.
- [schleinitz] J. von Schleinitz, L. Woerle, M. Graf, A. Schroeder, "Modeling ice friction for
  vehicle dynamics of a bobsled with application in driver evaluation and driving
  simulation", arXiv 2109.07252 (2021): longitudinal friction of bobsleigh runners as a
  correlation with the contact pressure (experiments + finite elements), lateral friction
  identified with a one-track model on 44 instrumented two-man runs: the form of the blade
  law (a friction coefficient that depends on the contact state, a lateral characteristic
  linear in slip that saturates, front and rear axle separately). Its fitted numbers were not
  available to this project; no value below is taken from it.
- [fast] B. Grzemba, R. Pohrt, "Ice-versus-steel friction: an advanced numerical approach for
  competitive winter sports applications", Lubricants 12(6), 203 (2024): runner friction as
  ice ploughing plus viscous shear of a melt film for general runner geometry (the F.A.S.T.
  model extended); a tilted blade steers. Ploughing grows with the load, the viscous part
  with the speed (about sqrt(v)); their sum is only weakly speed dependent.
- [kietzig] A.-M. Kietzig, S. G. Hatzikiriakos, P. Englezos, "Physics of ice friction",
  J. Appl. Phys. 107, 081101 (2010, review): steel on ice, the friction coefficient falls
  with the normal load in the frictional-heating regime (theories: mu ~ N^-1/2) and with the
  speed there (mu ~ v^-1/2), rises with speed in the hydrodynamic regime (mu ~ v^1/2).
- [fabric] sport fabrics sliding on snow, Lubricants 4(1), 7 (2016): friction coefficients
  0.19-0.48 (the closest measurement found for a race suit on ice).
- [position] Li Bo et al., "Aerodynamic Drag Reduction in Athletes' Sliding Position of
  Skeleton Using Wind Tunnel Tests", China Sport Science 43(8), 67-71 (2023): position
  changes reduce the drag of national-team athletes by 7.7-11.8 %.
- [rules] IBSF International Skeleton Rules (2015 edition; the thesis's ref. [18]): the mass
  rule is conditional: combined athlete + sled at most 115 kg (men) / 92 kg (women) with a
  sled of at most 43 / 35 kg; a heavier athlete may exceed the combined limit with a sled of
  at most 33 / 29 kg. Runners 0.34-0.38 m apart centre to centre, sled 0.80-1.20 m long,
  frame 0.08-0.20 m high.
- [ussa] U.S. Standard Atmosphere 1976 (NOAA, NASA, USAF): see
  :mod:`skeleton_exudyn.core.environment`.
- [energy] University of Southampton, nC2 news "Friction testing on ice" (30 Jan 2017):
  runner friction is around 40 % of the energy a skeleton descent loses (used only as a
  comparison for the energy budget, never to set a value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from skeleton_exudyn.core.environment import Environment
from skeleton_exudyn.core.params import CDA_SOURCED, SledParams
from skeleton_exudyn.core.specs import SolverSpec


@dataclass(frozen=True)
class Provenance:
    """What is known about one parameter (its value comes from the scene)."""

    name: str
    unit: str
    range: tuple[float, float] | None
    source: str
    tuned: str | None = None


_CONTACT = (
    "chosen, see skeleton_exudyn.model.laws: a numerical contact law, not a measured "
    "property of ice (1.0 mm static penetration per runner end under a quarter of 115 kg, "
    "about 0.35 of critical damping)"
)

PROVENANCE: tuple[Provenance, ...] = (
    Provenance(
        "athlete.preset",
        "-",
        None,
        "[rules]: men 115 kg, women 92 kg combined (the limit with a sled of at most 43 / 35 "
        "kg); the defaults are the men's. Women's drag area: no source (the men's body scaled "
        "geometrically; [position]'s elite men had less drag than its women)",
    ),
    Provenance(
        "sled.mass",
        "kg",
        (92.0, 115.0),
        "[rules] combined athlete + sled mass limit (men 115, women 92, with a sled of at most "
        "43 / 35 kg; a heavier athlete may exceed it with a sled of at most 33 / 29 kg); "
        "thesis 4.3: most athletes add ballast up to it",
    ),
    Provenance(
        "sled.height",
        "m",
        (1.55, 1.95),
        "thesis 4.3 (A. Frimpong, IBSF athlete page); women: men's body scaled by "
        "(92/115)^(1/3), chosen (no published dimensions found); range chosen (1.88 m in "
        "[tunnel])",
    ),
    Provenance(
        "sled.width",
        "m",
        (0.38, 0.50),
        "thesis 4.3 (its ref. [19]); women scaled as height; range chosen",
    ),
    Provenance(
        "sled.depth",
        "m",
        (0.19, 0.26),
        "thesis 4.3 (its ref. [19]); women scaled as height; range chosen",
    ),
    Provenance(
        "sled.a",
        "m",
        (0.0175, 0.6),
        "thesis 4.3.2 (0.0175 first, from its ref. [20]); the descent scenes use 0.35: chosen, "
        "a runner about 1 m long rests on the ice over most of its length ([rules] sled "
        "0.8-1.2 m), and 0.175 leaves the yaw mode too weak to survive a side-wall touch",
        tuned="thesis: 0.175 against the normal-force oscillations in curve 1 (Fig. 4.3-4.4)",
    ),
    Provenance(
        "sled.b",
        "m",
        (0.17, 0.19),
        "thesis 4.3: half the mean of the [rules] runner spacing 0.34-0.38 m",
    ),
    Provenance(
        "sled.c",
        "m",
        (0.08, 0.2),
        "thesis 4.3 ([rules] frame 0.08-0.20 m above the ice, athlete on top)",
    ),
    Provenance(
        "sled.iyy_scale",
        "-",
        None,
        "thesis 4.3.2",
        tuned="thesis: against the normal-force oscillations in curves (Fig. 4.3-4.4)",
    ),
    Provenance(
        "sled.ialpha_scale",
        "-",
        None,
        "thesis 4.3.2",
        tuned="thesis: against the normal-force oscillations in curves (Fig. 4.3-4.4)",
    ),
    Provenance(
        "sled.mu_front",
        "-",
        (0.0033, 0.0051),
        "[radar] (4.2 +- 0.9) x 10^-3, two-man bobsleigh runners at 1-10 m/s on level ice; "
        "thesis 4.3: the front half of a skeleton runner has a bobsleigh runner's geometry "
        "(thesis value 0.004). Blade law: the value at the reference load m g / 4 and speed "
        "sled.law_speed_ref",
    ),
    Provenance(
        "sled.mu_rear",
        "-",
        (0.0033, 0.006),
        "[radar] (the one direct measurement found; no separate value for the rear half is "
        "published); upper end: thesis 4.3's first estimate 0.006 (largest reported, 5.7e-3, "
        "its ref. [20])",
        tuned="thesis only: doubled to 0.012 to match a video's lateral motion (4.3.2), "
        "which 5.2.1 names as a possible cause of its slow split; not used here",
    ),
    Provenance(
        "sled.cs_front",
        "1/rad",
        (0.5, 11.5),
        "thesis law only (runner_law = 'thesis'; the blade law uses blade_cs_front): chosen, "
        "see skeleton_exudyn.core.params: no published lateral force vs slip angle of "
        "runners on ice found; thesis 4.3 bound C_s <= 11.5 (|C_s delta| <= 1 at 5 degrees); "
        "front below rear for directional stability",
        tuned="against the banked 25 m arc (settles within 1 degree of the equilibrium roll "
        "at 20-30 m/s; equal values drift up the wall), not against timing; thesis: 2.5 "
        "both, to a video (4.3.2)",
    ),
    Provenance(
        "sled.cs_rear",
        "1/rad",
        (0.5, 11.5),
        "thesis law only, chosen as sled.cs_front (the rear half, the spine, keeps the sled "
        "straight: thesis appendix A)",
        tuned="as sled.cs_front",
    ),
    Provenance(
        "sled.lateral_saturation",
        "-",
        None,
        "thesis 4.3: the lateral force cannot exceed the normal force",
    ),
    Provenance(
        "sled.cd",
        "-",
        (0.43, 0.64),
        "[tunnel] C_D A = 0.0553 m^2 (a trade article's remark, 80 W at 30 mph, air density "
        "not stated, 1.2 kg/m^3 assumed) over A_F = w d (0.1035 m^2 for the men's body); "
        "range +-20 %: whether the figure includes the sled is not stated either, position "
        "alone changes the drag by 8-12 % [position]; thesis: 0.38 (Roche et al.), C_D A = "
        "0.039 m^2. Women: no source for their drag area",
    ),
    Provenance(
        "sled.frontal_area",
        "m^2",
        None,
        "thesis 4.3: A_F = w d (shown resolved); setting it overrides",
    ),
    Provenance(
        "environment.temperature",
        "degC",
        (-20.0, 0.0),
        "chosen default -5 (winter air at a refrigerated track; set the day's value); range chosen",
    ),
    Provenance(
        "environment.pressure",
        "Pa",
        None,
        "[ussa] standard atmosphere at the track's start elevation unless set (weather moves "
        "it by about +-2 %)",
    ),
    Provenance(
        "environment.air_density",
        "kg/m^3",
        None,
        "[ussa] barometric formula + ideal gas law from temperature and pressure at the start "
        "elevation, exponential in the sled's altitude along the track (shown: at the start); "
        "set, a uniform density (thesis 4.3: 1.275, a sea-level value)",
    ),
    Provenance(
        "sled.frame_stiffness",
        "N m/rad",
        None,
        "chosen (extension): holds alpha to +-0.3 degrees under full M_alpha with compliant "
        "runners; 0 in the thesis",
    ),
    Provenance(
        "sled.frame_damping",
        "N m s/rad",
        None,
        "chosen (extension): damps the frame's torsion mode; 0 in the thesis",
    ),
    Provenance(
        "sled.toe_per_alpha",
        "-",
        None,
        "chosen (extension): 2 degrees of effective runner steer at full input "
        "(100 N m / frame_stiffness x 6.98), the authority the steering bench measured as "
        "enough to hold a line; 0 in the thesis",
        tuned="to the steering authority bench (yaw rate 0.16-0.18 rad/s after 1 s), not timing",
    ),
    Provenance(
        "sled.toe_from_input",
        "-",
        (0.0, 1.0),
        "chosen (extension): the descent scenes use 1 (the input's static twist steers; the "
        "passive twist from load transfer steers the sled off its line in curves)",
    ),
    Provenance(
        "sled.m_alpha_max",
        "N m",
        None,
        "thesis 4.3.2 (Fig. 4.5: beyond about 100 N m more input adds no yaw acceleration)",
    ),
    Provenance("sled.m_hs_max", "N m", None, "thesis 4.3.2 (chosen there: 'arbitrary')"),
    Provenance(
        "sled.bumper_x",
        "m",
        (0.3, 0.6),
        "chosen (extension): sled 0.8-1.2 m long [rules]",
    ),
    Provenance(
        "sled.bumper_y",
        "m",
        None,
        "chosen (extension): half the body width, 4.5 cm outside the runners",
    ),
    Provenance(
        "sled.bumper_z",
        "m",
        None,
        "chosen (extension): 7.5 cm above the runner contacts",
    ),
    Provenance(
        "sled.bumper_stiffness",
        "N/m",
        None,
        "chosen (extension): 0 = no body contact (thesis); descent scenes use the runners' 2.8e5",
    ),
    Provenance("sled.bumper_damping", "N s/m", None, "chosen: the runners' value"),
    Provenance(
        "sled.mu_body",
        "-",
        (0.1, 0.48),
        "[fabric] sport fabrics on snow 0.19-0.48 (no measurement on ice found); the default "
        "0.15 is chosen below it (ice is slipperier than snow), the lower bound 0.1 chosen",
    ),
    Provenance(
        "sled.runner_law",
        "-",
        None,
        "'thesis' (default: constant mu and C_s, thesis 3.3) or 'blade' (mu and the lateral "
        "coefficient depend on load and speed, form after [schleinitz], [fast], [kietzig]; "
        "scenes/park_city_autopilot.toml, the main descent). Under 'thesis' the blade_* and "
        "*_exponent fields are unused",
    ),
    Provenance(
        "sled.blade_cs_front",
        "1/rad",
        (5.0, 30.0),
        "chosen (blade law): lateral force per normal force per rad of slip of the front ends "
        "at m g / 4 and law_speed_ref. No published lateral force vs slip angle of a runner "
        "on ice was available ([schleinitz] identified one for bobsleigh runners; its numbers "
        "are not used): a blade edge in ice carries its side load at slip angles of tenths "
        "of a degree, so the range starts above the thesis law's 1.5-3.5 and ends at 30; "
        "front below rear for directional stability. Sampled over the range in the band",
    ),
    Provenance(
        "sled.blade_cs_rear",
        "1/rad",
        (10.0, 60.0),
        "chosen, as sled.blade_cs_front (twice the front's: the rear half, the spine, keeps "
        "the sled straight, thesis appendix A)",
    ),
    Provenance(
        "sled.blade_lateral_saturation",
        "-",
        (0.3, 1.0),
        "chosen (blade law): the side load per normal load at which a runner skids. A "
        "skeleton runner is a round bar, not a skate's edge; athletes skid in curves. 1 is "
        "the thesis's bound (4.3); above b / c = 1.44 a sled on a flat tips over. No "
        "measurement found",
    ),
    Provenance(
        "sled.mu_load_exponent",
        "-",
        (-0.33, 0.5),
        "blade law, mu ~ (N / N_ref)^-e: 0.5 the frictional-heating theories [kietzig]; "
        "negative = ploughing dominated, mu growing with load / contact pressure [fast] "
        "[schleinitz]; -0.33 chosen as that side's bound; default 0: [radar] measured one "
        "load only",
    ),
    Provenance(
        "sled.mu_speed_exponent",
        "-",
        (-0.5, 0.5),
        "blade law, mu ~ (v / v_ref)^e: -0.5 the frictional-heating (melt water) theory, +0.5 "
        "the hydrodynamic (viscous melt film) limit [kietzig] [fast]; default 0: no speed "
        "dependence detectable at 1-10 m/s [radar]; race speeds are 3-7 times v_ref",
    ),
    Provenance(
        "sled.lateral_load_exponent",
        "-",
        (0.0, 0.33),
        "chosen (blade law), C_s ~ (N / N_ref)^-e: 0 = side load proportional to the load (a "
        "plastic groove, whose depth grows with the load); 0.33 an elastic contact, whose "
        "depth grows as N^2/3",
    ),
    Provenance(
        "sled.lateral_speed_exponent",
        "-",
        (0.0, 0.5),
        "chosen (blade law), C_s ~ (v / v_ref)^-e: 0 = ploughing, speed independent; 0.5 = a "
        "melt film carrying the side load as it carries the viscous part [fast]",
    ),
    Provenance(
        "sled.law_speed_ref",
        "m/s",
        (1.0, 10.0),
        "blade law reference speed: 5 m/s, inside [radar]'s 1-10 m/s where mu_front / mu_rear "
        "were measured",
    ),
    Provenance("solver.contact_stiffness", "N/m", None, _CONTACT),
    Provenance("solver.contact_damping", "N s/m", None, _CONTACT),
)


def parameter_table(
    params: SledParams,
    *,
    environment: Environment | None = None,
    start_elevation: float | None = None,
    solver: SolverSpec | None = None,
    athlete: str | None = None,
    set_by: dict[str, str] | None = None,
) -> list[dict[str, Any]]:
    """Entries ``name, value, unit, range, source, tuned, set`` for the resolved values.

    ``solver`` : the run's solver settings (their contact law; None: the defaults).
    ``set`` says where the value comes from: ``set_by`` per dotted name (e.g. "scene",
    "athlete preset", "thesis preset"), else "default".
    """
    set_by = set_by or {}
    env = environment or Environment()
    solver = solver or SolverSpec()
    values: dict[str, Any] = {
        "athlete.preset": athlete or "men",  # the defaults are the men's body
        "environment.temperature": None if env.air_density is not None else env.temperature,
        "environment.pressure": (
            None
            if env.air_density is not None or start_elevation is None
            else env.start_pressure(start_elevation)
        ),
        "environment.air_density": params.air_density,
        "sled.frontal_area": params.area,
        "solver.contact_stiffness": solver.contact_stiffness,
        "solver.contact_damping": solver.contact_damping,
    }
    out = []
    for p in PROVENANCE:
        field = p.name.split(".", 1)[1]
        value = values[p.name] if p.name in values else getattr(params, field)
        out.append(
            {
                "name": p.name,
                "value": value,
                "unit": p.unit,
                "range": list(p.range) if p.range is not None else None,
                "source": p.source,
                "tuned": p.tuned,
                "set": set_by.get(p.name, "default"),
            }
        )
    return out


def derived_quantities(params: SledParams, drop: float | None = None) -> dict[str, float]:
    """Figures that follow from the parameters: drag area C_D A (m^2), the density's scale
    height (m, inf for uniform), the sourced drag area, the inertias (kg m^2)."""
    ixx, iyy, izz = params.inertia
    out = {
        "drag_area": params.cd * params.area,
        "sourced_drag_area": CDA_SOURCED,
        "air_scale_height": (
            1.0 / params.air_density_decay if params.air_density_decay > 0 else float("inf")
        ),
        "ixx": ixx,
        "iyy": iyy,
        "izz": izz,
        "i_alpha": params.i_alpha,
    }
    if drop is not None and params.air_density_decay > 0:
        out["air_density_after_drop"] = params.air_density * math.exp(
            params.air_density_decay * drop
        )
    return out


__all__ = ["PROVENANCE", "Provenance", "derived_quantities", "parameter_table"]
