"""The ocean beside the ice: the tide model, tidal constituents and the shallow-water kernels."""
