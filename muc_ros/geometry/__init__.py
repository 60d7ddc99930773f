"""Shared geometry at the bottom floor: rotations, cameras and projection, plain data types."""
