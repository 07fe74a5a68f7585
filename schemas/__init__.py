"""The YAML file formats (rig files, run matrices) as validated models."""
