"""Ice load series at the case's structures (``[[structure]]``): ``loads_<name>.nc``.

The ice at each structure is sampled exactly as the point series sample theirs (the
Gaussian sums of :class:`taichi_ice.output.points.PointSeries`, Eq. 6-7), every
``output.loads_interval`` s of simulated time; the load on the structure is computed from
those samples (:meth:`taichi_ice.loads.Structure.evaluate`, docs/loads.md).  Like the point
series, the samples are held in memory, stored in every restart file (a resumed run has
those before its checkpoint and takes the later ones again, so no record repeats), and
the file is written whole at the end through a temporary name.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..domain.keys import point_keys
from ..loads.structures import FAILURE_MODES, LOCKIN_FLAGS, Structure
from .points import PointSeries, write_stations

ICE_VARS = ("thickness", "ice_thickness", "concentration", "u_ice", "v_ice", "ice_speed")

# name -> (units, long name); the components' names come from the method
LOAD_VARS = {
    "force": ("N", "global horizontal ice force on the structure"),
    "force_x": ("N", "ice force, x-component (eastward on a lonlat grid)"),
    "force_y": ("N", "ice force, y-component (northward on a lonlat grid)"),
    "force_direction": ("degree", "direction the ice force points to, clockwise from +y "
                                  "(north on a lonlat grid): the ice's motion relative to "
                                  "the structure"),
    "load_frequency": ("Hz", "frequency of the ice load: a cone's breaking frequency "
                             "v / (c_b h_i); a vertical structure's natural frequency under "
                             "frequency lock-in"),
    "load_period": ("s", "period of the ice load, 1 / load_frequency"),
    "frequency_ratio": ("1", "load_frequency over the structure's natural frequency"),
    "stress_rate": ("MPa s-1", "stress rate of the ice at the structure, 8 C_R v / (pi w_e) "
                               "(Maattanen 1998)"),
}


def _flag_attrs(flags: dict, long_name: str) -> dict:
    return {"long_name": long_name,
            "flag_values": np.array(list(flags.values()), dtype=np.int8),
            "flag_meanings": " ".join(flags)}


class StructureLoads:
    """The structures of a case, their ice samples (:meth:`sample`) and their load files
    (:meth:`datasets`, :meth:`write`).

    Parameters
    ----------
    model : the model (its particles are sampled).
    cfg : the checked case; its ``structure`` list is non-empty.
    """

    def __init__(self, model, cfg: dict):
        keys = point_keys(cfg)
        self.structures = [Structure.from_case(t, cfg) for t in cfg["structure"]]
        self.series = PointSeries(model, [(s.name, *s.position(keys))
                                          for s in self.structures], key="structure")
        self.model = model

    @property
    def times(self) -> list:
        return self.series.times

    def sample(self) -> None:
        self.series.sample()

    def datasets(self, attrs: dict) -> dict:
        """One CF-1.8 ``timeSeries`` dataset per structure: the sampled ice, the load, its
        direction, failure mode, frequency and lock-in indicator."""
        base = self.series.datasets(attrs, period=False)   # (no tidal period here)
        out = {}
        for st in self.structures:
            ds = base[st.name]
            ds = ds.drop_vars([k for k in ds.data_vars if k in ("ssh", "u_ocean", "v_ocean")])
            ice = {k: ds[k].values for k in ICE_VARS}
            res = st.evaluate(ice_thickness=ice["ice_thickness"],
                              concentration=ice["concentration"], u=ice["u_ice"],
                              v=ice["v_ice"])
            gm = {"grid_mapping": ds["thickness"].attrs["grid_mapping"]} \
                if "grid_mapping" in ds["thickness"].attrs else {}
            for k, (units, long_name) in LOAD_VARS.items():
                if k in res:
                    ds[k] = ("time", np.asarray(res[k], float),
                             {"units": units, "long_name": long_name, **gm})
            for k, long_name in st.components.items():
                ds[k] = ("time", np.asarray(res[k], float),
                         {"units": "N", "long_name": f"ice force component {k}: "
                                                     f"{long_name}", **gm})
            ds["failure_mode"] = ("time", res["failure_mode"].astype(np.int8),
                                  {**_flag_attrs(FAILURE_MODES, "ice failure mode at the "
                                                 "structure"), **gm})
            ds["lockin"] = ("time", res["lockin"].astype(np.int8),
                            {**_flag_attrs(LOCKIN_FLAGS, "frequency lock-in indicator "
                                           "(vertical structures, Maattanen 1998)"), **gm})
            p = st.params
            info = {f"structure_{k}": (v if not isinstance(v, bool) else int(v))
                    for k, v in p.items() if v is not None and k != "name"
                    and not (k == "method" and st.method == "iso")}
            ds.attrs.pop("comment_series", None)
            ds.attrs.update(info, structure_load_method={
                "iso": "ISO 19906:2010 A.8.2.4.3.3 crushing",
                "croasdale": "Croasdale and Cammaert (1994), ISO 19906:2010 A.8.2.4.4.2",
                "ralston": "Ralston (1977), IEC 61400-3:2009 Annex E"}[st.method],
                comment_loads=" ".join(__doc__.split("\n\n")[1].split()))
            ds.attrs["title"] = f"{attrs.get('title', 'taichi_ice run')}: ice load on " \
                                f"{st.name}"
            out[st.name] = ds
        return out

    def write(self, out: Path, attrs: dict) -> list:
        """``loads_<name>.nc`` for each structure (written whole, through a temporary
        name)."""
        return write_stations(out, "loads", self.datasets(attrs))
