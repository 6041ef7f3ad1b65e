"""calbench: a calibration workbench for vision-guided harvesting robots."""

__version__ = "0.1.0"
