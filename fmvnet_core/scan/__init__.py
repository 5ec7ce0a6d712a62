"""Scan input: dataset file readers, PointCloud2 layouts, CDR and header stamps, ring indices (SU++'s RIG) and skewing."""
