"""bevlab: bird's-eye-view semantic segmentation of road scenes from the video of one onboard camera."""

__version__ = "0.1.0.dev0"
