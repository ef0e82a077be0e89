"""PCTL properties over PRISM models: parsing (through the shared grammar) and resolution.

``parse_properties(source, model)`` gives one :class:`Property` per property, its state formulas
already evaluated to boolean arrays over the model's states.
"""

from ridegen.pctl.properties import (
    Cumulative,
    Filter,
    Instantaneous,
    LongRun,
    Ltl,
    Multi,
    Next,
    Path,
    Property,
    StateFormula,
    Total,
    Until,
    load_model_with_properties,
    parse_properties,
    parse_property_text,
    property_constant_names,
)

__all__ = [
    "Cumulative",
    "Filter",
    "Instantaneous",
    "LongRun",
    "Ltl",
    "Multi",
    "Next",
    "Path",
    "Property",
    "StateFormula",
    "Total",
    "Until",
    "load_model_with_properties",
    "parse_properties",
    "parse_property_text",
    "property_constant_names",
]
