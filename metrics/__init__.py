"""EPDMS sub-metrics and their aggregation (layer 2). The scoring engine lands with the scoring issue."""
