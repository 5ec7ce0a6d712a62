"""Range image: projections and their LUT (SP, SU++), range images and KNNI, NLA back-projection, the pipeline."""
