"""The ensemble's statistics of the structure loads (``[[structure]]``, docs/loads.md):
which of the gathered ``load_<var>`` get a mean, spread and percentiles, and the fractions
of members in each state of the flag variables.  Used by
:func:`taichi_ice.driver.ensemble._statistics`; ``loads_<structure>_ensemble.png`` is drawn
by :func:`taichi_ice.viz.series.ensemble_loads_picture`.

The continuous variables (:data:`LOAD_STAT_VARS`) get the statistics of the fields.  The
flags do not: a mean failure mode (0 open water ... 3 bending) means nothing.  For them
what an engineer reads off an ensemble is how likely each state is: the fraction of the
finished members in each flag state at each time (``load_failure_mode_fraction``,
``load_lockin_fraction``), e.g. the chance that the ice is crushing against the pile at
hour 30, or that frequency lock-in is possible there.  The force's direction is left out
(an angle: its mean is that of force_x and force_y), as are the load frequency, period,
frequency ratio and stress rate (NaN whenever a member has no load, so their statistics
would be NaN at nearly every time a member is in open water or at rest).

The design figure is each member's largest force over the run: ``load_force_peak`` on
(member, structure), the peak of every finished member, with its mean, spread and
percentiles over the members (``load_force_peak_mean`` ...) on (structure): the spread
of the extreme, which the mean series does not give (its peak is lower whenever the
members peak at different times).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..loads.structures import COMPONENTS

# load_<var> with mean, spread and percentiles: the force, its components (those of the
# methods the case uses), the ice the structure sees
LOAD_STAT_VARS = ("force", "force_x", "force_y",
                  *dict.fromkeys(k for c in COMPONENTS.values() for k in c),
                  "thickness", "ice_thickness", "concentration", "ice_speed")
LOAD_FLAGS = ("failure_mode", "lockin")


def load_stat_names(sub) -> list:
    """The ``load_<var>`` of the combined dataset that get mean, spread and percentiles."""
    return [f"load_{v}" for v in LOAD_STAT_VARS if f"load_{v}" in sub]


def flag_fractions(sub) -> dict:
    """``load_<flag>_fraction`` on (structure, load_time, <flag>_state): the fraction of
    the members of ``sub`` (those that finished) whose flag is in each state.  The state
    coordinate holds the flag meanings, ``<flag>_flag`` the flag values; the fractions of
    a time add up to 1."""
    import xarray as xr
    out = {}
    n = sub.sizes["member"]
    for v in LOAD_FLAGS:
        name = f"load_{v}"
        if name not in sub:
            continue
        x = sub[name].load()
        values = np.asarray(x.attrs["flag_values"]).astype(np.int8).ravel()
        meanings = str(x.attrs["flag_meanings"]).split()
        dim = f"{v}_state"
        frac = xr.concat([(x == f).sum("member") / n for f in values], dim=dim)
        frac = frac.transpose(*[d for d in x.dims if d != "member"], dim)
        long = x.attrs.get("long_name", v)
        out[f"{name}_fraction"] = frac.assign_coords({
            dim: (dim, np.array(meanings, dtype=object),
                  {"long_name": f"state of the {v.replace('_', ' ')} flag"}),
            f"{v}_flag": (dim, values, {"long_name": f"flag value of the state ({v})"}),
        }).assign_attrs(units="1", long_name=f"fraction of the finished members in each "
                                             f"state of the {long}")
    return out


def peak_force(sub, percentiles) -> dict:
    """``load_force_peak`` (member, structure): each finished member's largest force at
    each structure over the run (0 where it never had a load), and its mean, spread
    (ddof = 1) and ``percentiles`` over the members on (structure)."""
    if "load_force" not in sub:
        return {}
    x = sub["load_force"].load()
    peak = x.max("load_time", skipna=True)
    a = {"units": x.attrs.get("units", "N")}
    q = np.asarray(percentiles, float)
    n = peak.sizes["member"]
    return {
        "load_force_peak": peak.assign_attrs(
            a, long_name="the member's largest ice force over the run",
            cell_methods="load_time: maximum"),
        "load_force_peak_mean": peak.mean("member").assign_attrs(
            a, long_name="ensemble mean of the members' largest ice force",
            cell_methods="load_time: maximum member: mean"),
        "load_force_peak_spread": peak.std("member", ddof=1 if n > 1 else 0).assign_attrs(
            a, long_name="ensemble spread (standard deviation) of the members' largest "
                         "ice force",
            cell_methods="load_time: maximum member: standard_deviation"),
        "load_force_peak_percentile": peak.quantile(q / 100.0, "member").rename(
            quantile="percentile").assign_coords(percentile=q).assign_attrs(
            a, long_name="ensemble percentiles of the members' largest ice force",
            cell_methods="load_time: maximum member: percentile"),
    }
