"""ODIN runtime: loads the generated controller and simulates the closed loop.

The runtime never imports SymPy; everything symbolic lives in derive/ and reaches the runtime
through generated/.
"""
__version__ = "0.1.0"
