"""taichi_ice"""
