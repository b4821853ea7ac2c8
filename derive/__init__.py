"""SymPy derivation of the ODIN inverse optimal tracking controller (shared/paper.md).

``python -m derive`` writes generated/ (see derive.emit).
"""
