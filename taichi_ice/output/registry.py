"""The output variables, described once: each variable's unit, long name and CF standard
name (and further attributes), as data that imports nothing.  The case loader
(:mod:`taichi_ice.config`) checks ``output.fields`` against :data:`FIELD_VARS`; the
descriptions of the files (:mod:`taichi_ice.output.variables`), the writers and the
pictures read them from here.
"""

REFERENCES = ("Wang R., Ji S., Yue Q.: Modified PIC method for numerical simulation of sea "
              "ice dynamics; Hibler W. D. (1979) J. Phys. Oceanogr. 9, 815-846; Shen H. T., "
              "Su J., Liu L. (2000) J. Comput. Phys. 165, 752-770")

# name: (units, long_name, CF standard_name or "", optional dict of further attributes)
FIELD_VARS = {
    "thickness": ("m", "mean sea-ice thickness N h_i (ice volume per unit area)",
                  "sea_ice_thickness", {"cell_methods": "area: mean"}),
    "ice_thickness": ("m", "thickness of the ice-covered part h_i (thickness / "
                           "concentration)", ""),
    "concentration": ("1", "sea-ice concentration N", "sea_ice_area_fraction",
                      {"cell_methods": "area: mean"}),
    "u": ("m s-1", "sea-ice velocity, x-component, at cell centres", "sea_ice_x_velocity"),
    "v": ("m s-1", "sea-ice velocity, y-component, at cell centres", "sea_ice_y_velocity"),
    "mass": ("kg m-2", "sea-ice mass per unit area M", "sea_ice_amount",
             {"cell_methods": "area: mean"}),
    "strength": ("N m-1", "ice strength P of Eq. (2) as a stress resultant",
                 "compressive_strength_of_sea_ice"),
    "divergence": ("s-1", "divergence of the ice velocity e11 + e22",
                   "divergence_of_sea_ice_velocity"),
    "shear": ("s-1", "maximum shear strain rate sqrt((e11 - e22)^2 + 4 e12^2), the second "
                     "invariant of the strain rate",
              "maximum_over_coordinate_rotation_of_sea_ice_horizontal_shear_strain_rate"),
    "total_deformation": ("s-1", "total deformation rate sqrt(divergence^2 + shear^2)", ""),
}
ICE_FIELDS = tuple(FIELD_VARS)
# "where there is ice", at the cell centres where the fields are written: the cell's
# concentration N (the grid's, from the particles) above ICE_PRESENT -- any ice at all, as
# SIMIP's "area: mean where sea_ice (comment: mask=siconc)".  The ice velocity is written
# only there (ICE_ONLY), FILL_VALUE (CMIP's 1e20, the variables' _FillValue) elsewhere:
# in open water the grid's velocity is that of no ice, which no average should take in
ICE_PRESENT = 0.0
FILL_VALUE = 1e20
ICE_ONLY = ("u", "v")
ICE_ONLY_COMMENT = ("written where the cell has ice (concentration > 0); _FillValue "
                    "elsewhere")
# diagnostics stored in single precision (7 digits; halves their share of fields.nc)
SINGLE = ("strength", "divergence", "shear", "total_deformation")
OCEAN_VARS = {
    "ssh": ("m", "sea-surface elevation of the tide model",
            "sea_surface_height_above_mean_sea_level"),
    "u_ocean": ("m s-1", "depth-averaged current, x-component (eastward on a lonlat grid), "
                         "at cell centres", "sea_water_x_velocity"),
    "v_ocean": ("m s-1", "depth-averaged current, y-component (northward on a lonlat grid), "
                         "at cell centres", "sea_water_y_velocity"),
}
FIELD_VARS.update(OCEAN_VARS)

# per output record, over the momentum solves since the record before (taichi_ice/core/solvers.py)
SOLVER_VARS = {
    "solver_iterations": ("1", "most iterations of a momentum solve since the previous "
                               "record", ""),
    "solver_residual": ("1", "largest final residual norm of a momentum solve since the "
                             "previous record, relative to its initial residual", ""),
    "solver_unconverged": ("1", "momentum solves since the previous record that did not "
                                "reach solver.tolerance or solver.residual_floor", ""),
}
SOLVER_DTYPES = {"solver_iterations": "i4", "solver_residual": "f8",
                 "solver_unconverged": "i4"}

PARTICLE_VARS = {
    "x": ("m", "particle x position", "projection_x_coordinate"),
    "y": ("m", "particle y position", "projection_y_coordinate"),
    "u": ("m s-1", "particle velocity, x-component", "sea_ice_x_velocity"),
    "v": ("m s-1", "particle velocity, y-component", "sea_ice_y_velocity"),
    "mass": ("kg", "particle mass (constant)", ""),
    "ice_thickness": ("m", "particle ice thickness h_i", ""),
    "concentration": ("1", "particle concentration N", "sea_ice_area_fraction"),
    "smoothing_length": ("m", "SPH smoothing length l (Eq. 18)", ""),
    "density": ("kg m-2", "SPH areal mass density M (Eq. 17)", "sea_ice_amount"),
}
IDENT_ATTRS = {"units": "1", "long_name": "particle number at seeding (ident), the same in "
                                         "every file of the run"}
# the variables of tracks.nc sampled at every record (mass is one value per trajectory)
TRACK_VARS = ("x", "y", "u", "v", "ice_thickness", "concentration")

# on a lonlat grid the x/y components are eastward/northward
EASTWARD = {"sea_ice_x_velocity": "eastward_sea_ice_velocity",
            "sea_ice_y_velocity": "northward_sea_ice_velocity",
            "sea_water_x_velocity": "eastward_sea_water_velocity",
            "sea_water_y_velocity": "northward_sea_water_velocity"}

# output.names = "simip": the CMIP6/SIMIP names (Notz et al. 2016, Geosci. Model Dev. 9,
# 3427-3446, and the CMIP6 SIday/SImon tables) of the variables that have one -- native
# name: (SIMIP name, units, long_name, standard_name, area's cell method, factor from
# the native units, written only where there is ice).  The fields are snapshots, so
# "time: point"; the other variables keep their names.
SIMIP_VARS = {
    "concentration": ("siconc", "%", "Sea-Ice Area Percentage (Ocean Grid)",
                      "sea_ice_area_fraction", "mean where sea", 100.0, False),
    "thickness": ("sivol", "m", "Sea-Ice Volume per Area", "sea_ice_thickness",
                  "mean where sea", 1.0, False),
    "ice_thickness": ("sithick", "m", "Sea-Ice Thickness", "sea_ice_thickness",
                      "mean where sea_ice", 1.0, True),
    "mass": ("simass", "kg m-2", "Sea-Ice Mass", "sea_ice_amount", "mean where sea", 1.0,
             False),
    "u": ("siu", "m s-1", "X-Component of Sea-Ice Velocity", "sea_ice_x_velocity",
          "mean where sea_ice", 1.0, True),
    "v": ("siv", "m s-1", "Y-Component of Sea-Ice Velocity", "sea_ice_y_velocity",
          "mean where sea_ice", 1.0, True),
    "strength": ("sicompstren", "N m-1", "Compressive Sea Ice Strength",
                 "compressive_strength_of_sea_ice", "mean where sea_ice", 1.0, True),
    "divergence": ("sidivvel", "s-1", "Divergence of the Sea-Ice Velocity Field",
                   "divergence_of_sea_ice_velocity", "mean where sea_ice", 1.0, True),
    "shear": ("sishevel", "s-1", "Maximum Shear of Sea-Ice Velocity Field",
              "maximum_over_coordinate_rotation_of_sea_ice_horizontal_shear_strain_rate",
              "mean where sea_ice", 1.0, True),
}
