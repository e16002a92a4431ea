"""cubli-drake: simulate, control and analyse reaction-wheel cube robots on Drake."""

__version__ = "0.1.0"
