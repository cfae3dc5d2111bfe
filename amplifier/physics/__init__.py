"""Pure physics kernels: floats (or numpy arrays where stated) in, floats out.

Each module implements one section of docs/physics.md and imports nothing from the rest of
the package, so a compiled path can reuse the same functions.
"""
