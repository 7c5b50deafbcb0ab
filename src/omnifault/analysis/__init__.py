"""Lie-algebra controllability of the fault modes (Lie brackets, accessibility rank condition)."""

from omnifault.analysis.lie import (
    SYMBOLS,
    ModeResult,
    NumericCheck,
    SymbolicFields,
    SymbolicMode,
    Symbols,
    analyse_modes,
    controllability,
    lie_bracket,
    mode_label,
    numeric_check,
    symbolic_fields,
    symbolic_mode,
    theta_symbols,
)

__all__ = [
    "SYMBOLS",
    "ModeResult",
    "NumericCheck",
    "SymbolicFields",
    "SymbolicMode",
    "Symbols",
    "analyse_modes",
    "controllability",
    "lie_bracket",
    "mode_label",
    "numeric_check",
    "symbolic_fields",
    "symbolic_mode",
    "theta_symbols",
]
