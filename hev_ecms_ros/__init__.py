"""hev_ecms_ros: driving-cycle prediction and predictive ECMS for parallel HEVs."""

__version__ = "0.1.0"
