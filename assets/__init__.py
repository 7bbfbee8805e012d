"""Bundled model configurations (see README.md); read through warpworm.worm.asset_path."""
