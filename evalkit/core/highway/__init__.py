"""The highway-env bridge: worlds are built and driven in highway-env's y-down frame, and leave it only through
:mod:`evalkit.core.highway.export`, which converts once into the evalkit world frame."""
