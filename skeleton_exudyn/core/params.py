"""Sled parameters (chapter 4 of the thesis, with the project's named extensions).

Every value is SI. ``SledParams.thesis()`` is the thesis set-up as published (chapter 4
after its tuning); the plain constructor gives the project's defaults, taken from the
sources listed per field in :mod:`skeleton_exudyn.core.provenance` (``skeleton params``):
runner friction from a radar-gun measurement on ice, the drag area from a wind-tunnel
figure, the air density from the scene's environment along the track, the men's rule-book
mass, plus the named extensions (separate front/rear cornering stiffness, a torsional frame
stiffness on alpha, the effective runner steer angle the frame deformation causes and the
body's contact with the walls). ``ATHLETE_PRESETS`` holds the men's and women's athlete +
sled bodies.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from skeleton_exudyn.core.environment import Environment

G = 9.81  # m/s^2, gravity along -Z of frame N

# Runner-ice laws (``model.laws.runner_law_nb``): "thesis" (constant mu and C_s, thesis 3.3)
# and "blade" (mu and the lateral coefficient scale with load and sliding speed).
RUNNER_LAWS = ("thesis", "blade")
LAW_EXPONENTS = (
    "mu_load_exponent",
    "mu_speed_exponent",
    "lateral_load_exponent",
    "lateral_speed_exponent",
)

# Drag area C_D A = 0.0553 m^2: a wind-tunnel figure of an elite skeleton athlete (about 80 W
# of drag at 30 mph, P = rho C_D A v^3 / 2 at rho = 1.2 kg/m^3), over the frontal area
# A_F = w d = 0.45 x 0.23 m of the default body (thesis 4.3).
CDA_SOURCED = 2.0 * 80.0 / (1.2 * (30.0 * 0.44704) ** 3)
CD_SOURCED = CDA_SOURCED / (0.45 * 0.23)
DEFAULT_AIR = Environment().air(0.0)

# Athlete + sled bodies by the rule book's largest combined mass (men 115 kg, women 92 kg).
# Men: the thesis's athlete (h 1.73 m, w 0.45 m, d 0.23 m, chapter 4.3). Women: no published
# dimensions were found; the men's body scaled geometrically at equal density, lengths by
# (92/115)^(1/3) = 0.928 (frontal area and so the drag area by 0.862; the inertias follow
# from the cuboid).
_WOMEN_SCALE = (92.0 / 115.0) ** (1.0 / 3.0)
ATHLETE_PRESETS: dict[str, dict[str, float]] = {
    "men": {"mass": 115.0, "height": 1.73, "width": 0.45, "depth": 0.23},
    "women": {
        "mass": 92.0,
        "height": round(1.73 * _WOMEN_SCALE, 4),
        "width": round(0.45 * _WOMEN_SCALE, 4),
        "depth": round(0.23 * _WOMEN_SCALE, 4),
    },
}


class SledParamError(ValueError):
    """A sled parameter outside its range: ``name``, the ``rule`` it must meet ("> 0",
    "in [0, 1]") and the ``value`` given; the message reads "NAME must be RULE, got VALUE"."""

    def __init__(self, name: str, rule: str, value: object) -> None:
        self.name, self.rule, self.value = name, rule, value
        super().__init__(f"{name} must be {rule}, got {value!r}")


@dataclass(frozen=True)
class SledParams:
    """Athlete + sled as one rigid body with four runner contacts.

    mass : kg. height, width, depth : m, the cuboid (h along x', w along y', d along z').
    a : half distance between the two contact points of one runner, m.
    b : half distance between the runners, m.  c : runner midpoints below the centre of mass, m.
    iyy_scale, ialpha_scale : the chapter-4 scalings of I_yy and I_alpha = s m (h^2 + d^2) / 12.
    mu_front, mu_rear : Coulomb friction coefficients.
    cs_front, cs_rear : cornering stiffness (lateral force per normal force per rad of slip);
        the thesis uses 2.5 for both.  lateral_saturation : bound on |C_s delta| (thesis: 1).
    cd : drag coefficient.  frontal_area : m^2 (None -> width * depth).
    air_density : kg/m^3 at the altitude air_z_ref (m); air_density_decay (1/m): the density
        falls as exp(-decay (z - air_z_ref)) with the altitude z of the centre of mass (0:
        uniform). A scene sets all three from its [environment] and the track's start
        elevation (:mod:`skeleton_exudyn.core.environment`); the plain default is the
        default environment (-5 degrees C, standard pressure) at z = 0.
    frame_stiffness, frame_damping : torsional stiffness (N m/rad) and damping (N m s/rad) of
        the frame on alpha (extension; 0 in the thesis).
    toe_per_alpha : effective runner steer angle per rad of alpha (extension: the bent runner
        carving; front contacts steer +toe, rear -toe; 0 in the thesis).
    toe_from_input : share (0..1) of that steer angle driven by the athlete's input alone,
        toe_per_alpha * M_alpha / frame_stiffness (the static twist the input causes), the
        rest by the total alpha. 0: all passive; passive twist from load transfer then
        steers the runners too (a destabilizing feedback in curves); 1: input only.
    m_alpha_max, m_hs_max : input limits, N m.
    bumper_x, bumper_y, bumper_z : body contact points (extension; off in the thesis) at
        (+-bumper_x, +-bumper_y, bumper_z) in frame B, m: the sides of the sled frame (its
        bumpers) and the athlete's shoulders/hips, where a real sled touches a wall.
        Defaults: 0.4 m fore/aft of the centre of mass (sled 0.8-1.2 m long), half the
        body width out (0.225 m, 4.5 cm outside the runners) and 7.5 cm above the runner
        contacts (z = -0.05 against c = 0.125).
    bumper_stiffness, bumper_damping : one-sided compliant law per body point, N/m and
        N s/m (0 stiffness: no body contact, as in the thesis and the plain defaults; the
        descent scenes use 2.8e5, the runners' value). Same law as the runners.
    mu_body : Coulomb friction of a body point sliding on ice (race suit and bumpers on ice;
        sport fabrics on snow 0.19-0.48, the closest measurement found).
    runner_law : "thesis" (default: constant mu and C_s, every value below then unused) or
        "blade". The blade law (``model.laws.runner_law_nb``): mu_front / mu_rear at
        the reference load m g / 4 per runner end and the reference speed law_speed_ref
        (m/s), times (N / N_ref)^-mu_load_exponent (v / v_ref)^mu_speed_exponent; lateral
        coefficient blade_cs_front / blade_cs_rear (per rad of slip, same references) times
        (N / N_ref)^-lateral_load_exponent (v / v_ref)^-lateral_speed_exponent, the lateral
        force per normal force saturated at blade_lateral_saturation (the runner skids).
        Exponents in [-1, 1].
    """

    mass: float = 115.0
    height: float = 1.73
    width: float = 0.45
    depth: float = 0.23
    a: float = 0.175
    b: float = 0.18
    c: float = 0.125
    iyy_scale: float = 0.675
    ialpha_scale: float = 0.325
    mu_front: float = 0.0042
    mu_rear: float = 0.0042
    cs_front: float = 1.5
    cs_rear: float = 3.5
    lateral_saturation: float = 1.0
    cd: float = CD_SOURCED
    frontal_area: float | None = None
    air_density: float = DEFAULT_AIR[0]
    air_z_ref: float = 0.0
    air_density_decay: float = DEFAULT_AIR[2]
    frame_stiffness: float = 2.0e4
    frame_damping: float = 200.0
    toe_per_alpha: float = 6.98
    toe_from_input: float = 0.0
    m_alpha_max: float = 100.0
    m_hs_max: float = 10.0
    bumper_x: float = 0.4
    bumper_y: float = 0.225
    bumper_z: float = -0.05
    bumper_stiffness: float = 0.0
    bumper_damping: float = 2000.0
    mu_body: float = 0.15
    runner_law: str = "thesis"
    blade_cs_front: float = 10.0
    blade_cs_rear: float = 20.0
    blade_lateral_saturation: float = 0.5
    mu_load_exponent: float = 0.0
    mu_speed_exponent: float = 0.0
    lateral_load_exponent: float = 0.0
    lateral_speed_exponent: float = 0.0
    law_speed_ref: float = 5.0

    def __post_init__(self) -> None:
        if self.runner_law not in RUNNER_LAWS:
            raise SledParamError("runner_law", f"one of {', '.join(RUNNER_LAWS)}", self.runner_law)
        positive = (
            "mass",
            "height",
            "width",
            "depth",
            "a",
            "b",
            "air_density",
            "m_alpha_max",
            "m_hs_max",
            "lateral_saturation",
            "law_speed_ref",
            "blade_lateral_saturation",
        )
        nonneg = (
            "c",
            "iyy_scale",
            "ialpha_scale",
            "mu_front",
            "mu_rear",
            "cs_front",
            "cs_rear",
            "cd",
            "frame_stiffness",
            "frame_damping",
            "toe_per_alpha",
            "bumper_x",
            "bumper_y",
            "bumper_stiffness",
            "bumper_damping",
            "mu_body",
            "toe_from_input",
            "air_density_decay",
            "blade_cs_front",
            "blade_cs_rear",
        )
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SledParamError(name, "> 0", v)
        for name in nonneg:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SledParamError(name, ">= 0", v)
        if self.toe_from_input > 1.0:
            raise SledParamError("toe_from_input", "in [0, 1]", self.toe_from_input)
        if not np.isfinite(self.air_z_ref):
            raise SledParamError("air_z_ref", "finite", self.air_z_ref)
        for name in LAW_EXPONENTS:
            v = getattr(self, name)
            if not (np.isfinite(v) and abs(v) <= 1.0):
                raise SledParamError(name, "in [-1, 1]", v)
        if not np.isfinite(self.bumper_z):
            raise SledParamError("bumper_z", "finite", self.bumper_z)
        if self.frontal_area is not None and not self.frontal_area > 0:
            raise SledParamError("frontal_area", "> 0", self.frontal_area)

    @classmethod
    def thesis(cls, **overrides: float) -> SledParams:
        """The thesis's chapter-4 set-up: mu 0.004 front / 0.012 rear (after its tuning),
        C_D = 0.38 on A_F = w d, rho = 1.275 kg/m^3 uniform, C_s = 2.5 front and rear, no
        frame stiffness, no toe, no body contact."""
        base = dict(
            mu_front=0.004,
            mu_rear=0.012,
            cd=0.38,
            air_density=1.275,
            air_density_decay=0.0,
            cs_front=2.5,
            cs_rear=2.5,
            frame_stiffness=0.0,
            frame_damping=0.0,
            toe_per_alpha=0.0,
            bumper_stiffness=0.0,
            runner_law="thesis",
        )
        base.update(overrides)
        return cls(**base)

    def with_(self, **changes: float) -> SledParams:
        """A copy with some fields changed."""
        return replace(self, **changes)

    @property
    def area(self) -> float:
        """Frontal area A_F, m^2."""
        return self.width * self.depth if self.frontal_area is None else self.frontal_area

    @property
    def inertia(self) -> np.ndarray:
        """(3,) principal moments of inertia in frame B, kg m^2 (cuboid, chapter-4 scaling)."""
        m, h, w, d = self.mass, self.height, self.width, self.depth
        return np.array(
            [
                m * (w * w + d * d) / 12.0,
                self.iyy_scale * m * (h * h + d * d) / 12.0,
                m * (h * h + w * w) / 12.0,
            ]
        )

    @property
    def i_alpha(self) -> float:
        """Inertia of the runner-angle coordinate alpha, kg m^2."""
        m, h, d = self.mass, self.height, self.depth
        return self.ialpha_scale * m * (h * h + d * d) / 12.0

    def as_dict(self) -> dict[str, float | None]:
        """The parameters by field name (SI units)."""
        return asdict(self)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every parameter field, in declaration order."""
        return tuple(f.name for f in fields(cls))
