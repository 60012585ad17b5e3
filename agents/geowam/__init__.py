"""GeoWAM in miniature: a visual-geometry world action model (``shared/specs/geowam.md`` §7)."""
