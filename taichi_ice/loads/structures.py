"""A structure of a case (a ``[[structure]]`` table) and the ice load on it from the ice
the model samples there.

The ice that meets the structure is level ice of the thickness of the ice-covered part,
h_i (the point series' ``ice_thickness``), moving at the sampled ice velocity (u, v); the
structure is fixed, so that is also the relative motion.  The load is zero (failure mode
``open_water``) where the sampled concentration is below ``min_concentration`` (default
0.15) and zero (``ice_at_rest``) where the ice speed is below ``min_speed`` (default
0.005 m/s): a static load of ice at rest -- thermal expansion, a frozen-in structure --
is not what these methods give.  Elsewhere the force is the level-ice load of the
structure's kind and method (:mod:`.iso`, :mod:`.cones`) for h_i, whatever the
concentration above the threshold, pointing along the ice's motion.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from . import cones, iso

# failure_mode's flag values, and the lock-in indicator's (CF flag_values/flag_meanings)
FAILURE_MODES = {"open_water": 0, "ice_at_rest": 1, "crushing": 2, "bending": 3}
LOCKIN_FLAGS = {"not_assessed": -1, "no_lockin": 0, "lockin_possible": 1}

# the load's components by method: name -> long name
COMPONENTS = {
    "croasdale": {"H_B": "breaking", "H_P": "pushing the ice sheet through the rubble pile",
                  "H_R": "pushing the ice up the slope through the rubble (ride-up)",
                  "H_L": "lifting the rubble above the advancing ice",
                  "H_T": "turning the ice blocks at the top of the cone"},
    "ralston": {"H_B": "breaking", "H_R": "ride-up of the broken ice"},
    "iso": {},
}


@dataclass(frozen=True)
class Structure:
    """One structure: its case table (``params``, every key of
    :data:`taichi_ice.schema.STRUCTURE`, checked) and the physical constants.

    Parameters
    ----------
    params : the checked ``[[structure]]`` table.
    rho_ice, rho_water : densities (kg/m3).  gravity : g (m/s2).
    """

    params: dict
    rho_ice: float = 910.0
    rho_water: float = 1010.0
    gravity: float = 9.81
    method: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", self.params["method"]
                           if self.params["kind"] == "cone" else "iso")

    @classmethod
    def from_case(cls, table: dict, cfg: dict) -> "Structure":
        ph = cfg["physics"]
        return cls(dict(table), rho_ice=ph["rho_ice"], rho_water=ph["rho_water"],
                   gravity=ph["gravity"])

    @property
    def name(self) -> str:
        return str(self.params["name"])

    def position(self, keys: tuple) -> tuple:
        """The position in the domain's point coordinates ``keys`` (("x", "y") or
        ("lon", "lat"))."""
        return tuple(float(self.params[k]) for k in keys)

    @property
    def components(self) -> dict:
        return COMPONENTS[self.method]

    def level_ice_force(self, h: ArrayLike) -> dict[str, np.ndarray]:
        """The load's total (N) and components for level ice of thickness ``h`` (m, > 0)."""
        p = self.params
        h = np.asarray(h, float)
        if self.method == "iso":
            out = iso.crushing_iso(h=h, w=p["diameter"], c_r=p["crushing_strength"],
                                   aspect_ratio=p["aspect_ratio"])
            return {"total": out["total"]}
        rideup = p["rideup"] if p["rideup"] is not None else p["rideup_factor"] * h
        if self.method == "ralston":
            return cones.cone_ralston(h=h, diameter=p["diameter"],
                                      top_diameter=p["top_diameter"], angle=p["angle"],
                                      friction=p["friction"],
                                      flexural_strength=p["flexural_strength"],
                                      rideup=rideup, rho_ice=self.rho_ice,
                                      gravity=self.gravity)
        return cones.cone_croasdale(
            h=h, diameter=p["diameter"], angle=p["angle"], friction=p["friction"],
            flexural_strength=p["flexural_strength"], rideup=rideup,
            porosity=p["porosity"], rubble_angle=p["rubble_angle"],
            rubble_friction_angle=p["rubble_friction_angle"],
            ice_friction=p["ice_friction"], youngs_modulus=p["youngs_modulus"],
            poisson=p["poisson"], rho_water=self.rho_water, rho_ice=self.rho_ice,
            cohesion=p["cohesion"], gravity=self.gravity)

    def evaluate(self, *, ice_thickness: ArrayLike, concentration: ArrayLike, u: ArrayLike,
                 v: ArrayLike) -> dict[str, np.ndarray]:
        """The load on the structure from sampled ice (arrays of one shape): h_i (m),
        concentration N, velocity u, v (m/s; x/y, or east/north on a lonlat grid).

        Returns
        -------
        dict of arrays: ``force`` (N), ``force_x``, ``force_y`` (N), ``force_direction``
        (degree, where the force points to, clockwise from +y: the ice's direction of
        motion), ``failure_mode`` (:data:`FAILURE_MODES`), the method's components (N),
        ``load_frequency`` (Hz) and ``load_period`` (s): a cone's breaking frequency and
        period, a vertical structure's natural frequency under lock-in (NaN otherwise);
        ``lockin`` (:data:`LOCKIN_FLAGS`); ``frequency_ratio`` (load frequency over the
        natural frequency, NaN without one); vertical: ``stress_rate`` (MPa/s).
        """
        p = self.params
        h = np.asarray(ice_thickness, float)
        n = np.asarray(concentration, float)
        u, v = np.asarray(u, float), np.asarray(v, float)
        speed = np.hypot(u, v)
        ice = np.isfinite(h) & np.isfinite(n) & (n >= p["min_concentration"]) & (h > 0)
        moving = ice & np.isfinite(speed) & (speed >= p["min_speed"])
        hs = np.where(moving, h, 1.0)                     # a safe thickness elsewhere
        forces = self.level_ice_force(hs)
        total = np.where(moving, forces["total"], 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ex, ey = np.where(moving, u / speed, 0.0), np.where(moving, v / speed, 0.0)
        mode = np.where(~ice, FAILURE_MODES["open_water"],
                        np.where(~moving, FAILURE_MODES["ice_at_rest"],
                                 FAILURE_MODES["crushing"] if self.method == "iso"
                                 else FAILURE_MODES["bending"])).astype(np.int8)
        direction = np.where(moving, np.degrees(np.arctan2(ex, ey)) % 360.0, np.nan)
        out = {"force": total, "force_x": total * ex, "force_y": total * ey,
               "force_direction": direction, "failure_mode": mode}
        for k in self.components:
            out[k] = np.where(moving, forces[k], 0.0)
        fn = p["natural_frequency"]
        if self.method == "iso":
            lock = iso.lockin_maattanen(v=np.where(moving, speed, 0.0), h=hs,
                                        w=p["diameter"], c_r=p["crushing_strength"],
                                        natural_frequency=fn)
            freq = np.where(moving, lock["frequency"], np.nan)
            flag = np.where(moving, lock["lockin"], LOCKIN_FLAGS["not_assessed"]
                            if fn is None else LOCKIN_FLAGS["no_lockin"])
            out["stress_rate"] = np.where(moving, lock["stress_rate"], np.nan)
        else:
            period = cones.breaking_period(h=hs, v=np.where(moving, speed, 1.0),
                                           c_b=p["breaking_length"])
            freq = np.where(moving, 1.0 / period, np.nan)
            flag = np.full(h.shape, LOCKIN_FLAGS["not_assessed"])
        out["load_frequency"] = freq
        with np.errstate(divide="ignore"):
            out["load_period"] = np.where(np.isfinite(freq), 1.0 / freq, np.nan)
        out["lockin"] = np.asarray(flag).astype(np.int8)
        out["frequency_ratio"] = freq / fn if fn is not None else np.full(h.shape, np.nan)
        return out
