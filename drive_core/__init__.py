"""DRiVE Studio core library: Gaussians, file formats, the splat renderer, rigging, motion."""

__version__ = "0.1.0"
