"""GeoWAM in miniature: a visual-geometry world action model (``docs/geowam.md``)."""
